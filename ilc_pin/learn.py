"""Learn from a config file: load, build and run it into a result folder (the Python API
behind `ilc-pin run`)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

from ilc_pin.loop import Progress

if TYPE_CHECKING:
    from ilc_pin.config.sections import Config


def default_out_dir(name: str) -> Path:
    """Where a run of config `name` goes when no folder is given: runs/<name> (a config's
    name is a plain file name, checked by `config.check_name`)."""
    from ilc_pin.config.sections import check_name

    return Path("runs") / check_name(name)


def run_config(config_path: "str | Path | Config", out: str | Path | None = None,
               resume: bool = False, on_trial: Callable[[Progress], None] | None = None,
               on_start: Callable[[str], None] | None = None,
               overrides: Sequence[str] = (), restart: bool = False,
               max_memory_mb: float | None = None, max_disk_mb: float | None = None
               ) -> tuple[dict[str, Any], Path]:
    """Load, build and run one config; returns (summary, result folder).

    out: the result folder (default runs/<config name>); resume: continue the run in it;
    restart: first delete the earlier run in it (only if it is an ilc-pin result folder);
    max_memory_mb, max_disk_mb: the per-trial budget (`budget.py`; None: the defaults),
    checked before anything is built. on_trial is called after every trial; on_start
    receives one line saying what runs where (and where a resume goes on). config_path
    may be a validated `Config` (a sweep member's); overrides: `PATH=VALUE` strings set in
    the config file's values before validation (`ilc-pin run --set`).
    When trial 0 diverges, the returned summary also says whether the plant alone is
    unstable at dt ("plant_alone_unstable", not written to disk).
    """
    from ilc_pin.store import budget, results
    from ilc_pin.config.sections import Config, load_config
    from ilc_pin.errors import ConfigError
    from ilc_pin.experiment import build_experiment
    from ilc_pin.model.build import build_robot
    from ilc_pin.store.lock import folder_lock

    if resume and restart:
        raise ConfigError("--resume continues the run in a folder and --restart deletes it: "
                          "give one of them")
    cfg = (config_path if isinstance(config_path, Config)
           else load_config(config_path, overrides))
    out_dir = Path(out) if out is not None else default_out_dir(str(cfg.name))
    if cfg.plant.type == "franka":  # the client libraries, before anything is built
        from ilc_pin.session.franka import check_clients

        check_clients(cfg)
    estimate = budget.estimate_for(cfg, build_robot(cfg.robot))
    budget.check(estimate, max_memory_mb, max_disk_mb, cfg.stop.max_iterations, out_dir)
    experiment = build_experiment(cfg)
    if on_start:
        on_start(f"{cfg.name}: {experiment.robot.name} ({experiment.robot.nv} joints), "
                 f"N = {cfg.time.N} samples")
        note = getattr(experiment.plant, "note", "")
        if note:
            on_start(f"note: {note}")

    def resuming(k: int, ended: str | None) -> None:
        if not on_start:
            return
        if ended is not None:
            on_start(f"nothing to resume: the run in {out_dir} has ended ({ended}, {k} trials); "
                     "its files are unchanged. Start it over with --restart")
        elif k:
            on_start(f"resuming {out_dir} at trial {k} ({k} finished trials kept)")
        else:
            on_start(f"writing {out_dir}")

    with folder_lock(out_dir, "run"):
        if restart:
            removed = results.clear_run(out_dir)
            if on_start and removed:
                on_start(f"restart: removed the earlier run in {out_dir} ({removed} files)")
        if cfg.plant.type == "external":  # every trial through the session of `ilc-pin step`
            from ilc_pin.session.external import run_external

            return run_external(cfg, out_dir, resume, on_trial), out_dir
        if cfg.plant.type == "franka":  # the same, each trial played on the arm
            from ilc_pin.session.external import run_external
            from ilc_pin.session.franka import franka_player

            with franka_player(cfg, tuple(experiment.robot.joint_names), out_dir) as arm:
                return run_external(cfg, out_dir, resume, on_trial, player=arm), out_dir
        summary = experiment.loop.run(out_dir, experiment.resolved_config, resume=resume,
                                      on_trial=on_trial, on_resume=resuming)
    if summary["stop_reason"] == "diverged" and summary["iterations"] == 0:
        from ilc_pin.model.gains import plant_alone_unstable

        summary = {**summary, "plant_alone_unstable": plant_alone_unstable(
            experiment.plant, experiment.runner.q0)}
    return summary, out_dir
