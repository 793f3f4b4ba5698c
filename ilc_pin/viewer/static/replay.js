// The ilc-pin replay page: a 3-D replay (meshcat's three.js viewer) and uPlot charts that
// follow its time cursor. Data: window.ilcData (see ilc_pin/viewer/bundle.py); live pages
// (window.ilcLive) poll the server for new trials. Test hook: window.ilcViewer.
(function () {
  "use strict";
  var times = window.ilcTimes = { start: performance.now() };
  var D = window.ilcData, LIVE = window.ilcLive || null;
  var THREE = MeshCat.THREE;
  var TRACE_FIRST = [0.84, 0.15, 0.16], TRACE_LAST = [0.12, 0.30, 0.80];
  var REFERENCE = 0x1a9e40, GHOST = 0xf08c00, MARKER = 0x111111, CURSOR = "#d6008f";
  var AXIS_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                     "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
  var HOLD_S = 0.4;

  function bytes(b64) {
    var s = atob(b64), out = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
    return out.buffer;
  }
  function f32(b64) { return new Float32Array(bytes(b64)); }
  function index(b64, kind) { return kind === "u2" ? new Uint16Array(bytes(b64)) : new Uint32Array(bytes(b64)); }
  function el(id) { return document.getElementById(id); }
  function fmt(x, d) { return x === null || x === undefined || !isFinite(x) ? "–" : Number(x).toPrecision(d || 3); }
  function mix(a, b, w) { return a.map(function (x, i) { return x + w * (b[i] - x); }); }
  function hex(rgb) { return "#" + rgb.map(function (c) { return ("0" + Math.round(255 * c).toString(16)).slice(-2); }).join(""); }

  // ---- data ------------------------------------------------------------------------
  var tArr = f32(D.t), NS = D.samples, NQ = D.nq, NV = D.nv, M = D.m;
  var ref = { path: f32(D.reference.path), beads: f32(D.reference.beads),
              q: D.reference.q ? f32(D.reference.q) : null };
  var trials = [];      // decoded trials, by position (index == position)
  function decode(t) {
    return { index: t.index, J: t.J, diverged: t.diverged, phase: t.phase, probe: t.probe,
             fromMotion: t.from_motion,
             finite: t.finite, q: f32(t.q), path: f32(t.path), e: f32(t.e), u: f32(t.u),
             arrived: performance.now() };
  }
  D.trials.forEach(function (t) { trials[t.index] = decode(t); });
  var status = D.status || {};

  // ---- state -----------------------------------------------------------------------
  var S = { chosen: [], pos: 0, t: 0, playing: false, speed: 1, holdUntil: 0, follow: !!LIVE };
  function lastIndex() { return trials.length - 1; }
  S.chosen = D.initial && D.initial.length ? D.initial.slice().sort(function (a, b) { return a - b; }) : lastIndex() > 0 ? [0, lastIndex()] : [0];
  S.speed = D.speed || 1;
  function current() { return trials[S.chosen[S.pos]]; }
  function sampleAt(t) {  // the last sample at or before t
    var lo = 0, hi = NS - 1;
    while (lo < hi) { var mid = (lo + hi + 1) >> 1; if (tArr[mid] <= t + 1e-9) lo = mid; else hi = mid - 1; }
    return lo;
  }

  // ---- 3-D scene -------------------------------------------------------------------
  // A software renderer (SwiftShader, llvmpipe) gets no multisampling: it costs 4x a frame
  // there. The first context tells which renderer this is; only a GPU gets a second one.
  function softwareGL(r) {
    var gl = r.getContext(), ext = gl.getExtension("WEBGL_debug_renderer_info");
    return /swiftshader|llvmpipe|software/i.test(ext ? gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : "");
  }
  var renderer = new THREE.WebGLRenderer({ antialias: false, alpha: true });
  var SOFTWARE = softwareGL(renderer);
  if (!SOFTWARE) {
    renderer.dispose();
    renderer = new THREE.WebGLRenderer({ antialias: true, alpha: true });
  }
  // While playing, a software renderer draws at 0.6 of the resolution (a frame costs a
  // third); paused, at full resolution.
  function resolution() {
    var r = SOFTWARE && S.playing ? 0.6 : (window.devicePixelRatio || 1);
    if (renderer.getPixelRatio() !== r) { viewer.renderer.setPixelRatio(r); viewer.set_3d_pane_size(); }
  }
  el("scene").appendChild(renderer.domElement);
  var viewer = new MeshCat.Viewer(el("scene"), true, renderer);
  window.viewer = viewer;
  // meshcat sizes its canvas to the window's height; the scene pane is shorter (header, controls)
  var paneSize = viewer.set_3d_pane_size;
  viewer.set_3d_pane_size = function (w, h) {
    return paneSize.call(viewer, w === undefined ? el("scene").clientWidth : w,
                         h === undefined ? el("scene").clientHeight : h);
  };
  if (viewer.gui) viewer.gui.domElement.style.display = "none";
  viewer.set_property(["Background"], "top_color", [0.97, 0.97, 0.98]);
  viewer.set_property(["Background"], "bottom_color", [0.78, 0.81, 0.86]);
  var root = new THREE.Group();
  viewer.scene.add(root);

  var geometries = D.meshes.map(function (m) {
    var g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(f32(m.vertices), 3));
    g.setIndex(new THREE.BufferAttribute(index(m.faces, m.index), 1));
    g.computeVertexNormals();
    return g;
  });
  function arm(ghost) {
    var group = new THREE.Group(), nodes = [];
    D.parts.forEach(function (p) {
      var node = new THREE.Group();
      node.matrixAutoUpdate = false;
      p.meshes.forEach(function (id) {
        var c = D.meshes[id].color, mat;
        if (ghost) {
          // pushed back in depth: where it coincides with the arm the arm wins cleanly
          mat = new THREE.MeshLambertMaterial({ color: GHOST, transparent: true, opacity: 0.45,
                                               depthWrite: false, polygonOffset: true,
                                               polygonOffsetFactor: 4, polygonOffsetUnits: 8 });
        } else {
          mat = new THREE.MeshLambertMaterial({ color: new THREE.Color(c[0], c[1], c[2]),
                                               transparent: c[3] < 1, opacity: c[3] });
        }
        var mesh = new THREE.Mesh(geometries[id], mat);
        mesh.scale.set(p.scale[0], p.scale[1], p.scale[2]);
        if (ghost) mesh.renderOrder = 2;
        node.add(mesh);
      });
      group.add(node);
      nodes.push(node);
    });
    root.add(group);
    return { group: group, nodes: nodes };
  }
  times.meshes = performance.now();
  var robot = arm(false);
  var ghost = ref.q ? arm(true) : null;

  var jointPlacements = D.kinematics.map(function (j) { return new THREE.Matrix4().fromArray(j.placement); });
  var partPlacements = D.parts.map(function (p) { return new THREE.Matrix4().fromArray(p.placement); });
  var motion = new THREE.Matrix4(), axis = new THREE.Vector3();
  function fk(q, off) {  // world placement of every joint (0: the universe)
    var out = [new THREE.Matrix4()];
    D.kinematics.forEach(function (j, k) {
      var qi = q[off + j.iq];
      axis.set(j.axis[0], j.axis[1], j.axis[2]);
      if (j.type === "R") motion.makeRotationAxis(axis, qi);
      else if (j.type === "U") motion.makeRotationAxis(axis, Math.atan2(q[off + j.iq + 1], qi));
      else motion.makeTranslation(axis.x * qi, axis.y * qi, axis.z * qi);
      out.push(out[j.parent].clone().multiply(jointPlacements[k]).multiply(motion));
    });
    return out;
  }
  function pose(a, q, off) {
    var oMi = fk(q, off);
    D.parts.forEach(function (p, i) {
      a.nodes[i].matrix.copy(oMi[p.joint]).multiply(partPlacements[i]);
      a.nodes[i].matrixWorldNeedsUpdate = true;
    });
  }

  // sizes from the scene's extent
  var extent = (function () {
    var lo = [1e9, 1e9, 1e9], hi = [-1e9, -1e9, -1e9], p = ref.path;
    for (var i = 0; i < p.length; i += 3) for (var a = 0; a < 3; a++) {
      if (isFinite(p[i + a])) { lo[a] = Math.min(lo[a], p[i + a]); hi[a] = Math.max(hi[a], p[i + a]); }
    }
    return Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 0.5 * D.reach, 0.1);
  })();
  var R = 0.006 * extent;

  function tube(p, radius, sides) {  // a tube around the polyline p (flat xyz), parallel transport
    var pts = [];
    for (var i = 0; i < p.length; i += 3) {
      if (!isFinite(p[i]) || !isFinite(p[i + 1]) || !isFinite(p[i + 2])) break;
      pts.push(new THREE.Vector3(p[i], p[i + 1], p[i + 2]));
    }
    var n = pts.length, pos = new Float32Array(Math.max(n, 1) * sides * 3), idx = [];
    if (n < 2) return { geometry: null, n: n, points: pts };
    var normal = new THREE.Vector3(), tangent = new THREE.Vector3(), bi = new THREE.Vector3();
    var t0 = pts[1].clone().sub(pts[0]).normalize();
    normal.set(0, 0, 1).cross(t0);
    if (normal.length() < 1e-6) normal.set(1, 0, 0).cross(t0);
    normal.normalize();
    for (var k = 0; k < n; k++) {
      var a = pts[Math.max(k - 1, 0)], b = pts[Math.min(k + 1, n - 1)];
      tangent.copy(b).sub(a);
      if (tangent.length() < 1e-12) tangent.copy(t0); else tangent.normalize();
      normal.addScaledVector(tangent, -normal.dot(tangent));
      if (normal.length() < 1e-9) normal.set(0, 0, 1).cross(tangent);
      normal.normalize();
      bi.copy(tangent).cross(normal);
      for (var s = 0; s < sides; s++) {
        var w = 2 * Math.PI * s / sides, c = Math.cos(w) * radius, d = Math.sin(w) * radius, o = (k * sides + s) * 3;
        pos[o] = pts[k].x + c * normal.x + d * bi.x;
        pos[o + 1] = pts[k].y + c * normal.y + d * bi.y;
        pos[o + 2] = pts[k].z + c * normal.z + d * bi.z;
      }
    }
    for (var k2 = 0; k2 < n - 1; k2++) for (var s2 = 0; s2 < sides; s2++) {
      var a2 = k2 * sides + s2, b2 = k2 * sides + (s2 + 1) % sides;
      idx.push(a2, b2, a2 + sides, b2, b2 + sides, a2 + sides);
    }
    var g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(pos, 3));
    g.setIndex(idx);
    g.computeVertexNormals();
    return { geometry: g, n: n, points: pts };
  }
  var SIDES = 8;
  var refTube = tube(ref.path, 0.45 * R, SIDES);
  var refGroup = new THREE.Group();
  var refMat = new THREE.MeshLambertMaterial({ color: REFERENCE });
  if (refTube.geometry) refGroup.add(new THREE.Mesh(refTube.geometry, refMat));
  var bead = new THREE.SphereGeometry(1.7 * R, 12, 8);
  for (var b = 0; b < ref.beads.length; b += 3) {
    var m = new THREE.Mesh(bead, refMat);
    m.position.set(ref.beads[b], ref.beads[b + 1], ref.beads[b + 2]);
    refGroup.add(m);
  }
  root.add(refGroup);
  var marker = new THREE.Mesh(new THREE.SphereGeometry(3.2 * R, 16, 12),  // drawn over the arm
                              new THREE.MeshLambertMaterial({ color: MARKER, emissive: 0x222222, depthTest: false, transparent: true }));
  marker.renderOrder = 10;
  root.add(marker);

  var traces = {};      // trial index -> {mesh, n}
  function traceColor(i) {
    var c = S.chosen, k = c.indexOf(i);
    return c.length < 2 ? TRACE_LAST : mix(TRACE_FIRST, TRACE_LAST, k / (c.length - 1));
  }
  function trace(i) {
    if (!traces[i]) {
      var tb = tube(trials[i].path, R, SIDES);
      var mesh = tb.geometry ? new THREE.Mesh(tb.geometry, new THREE.MeshLambertMaterial()) : null;
      if (mesh) root.add(mesh);
      traces[i] = { mesh: mesh, n: tb.n };
    }
    return traces[i];
  }
  function drawTraces(k) {
    Object.keys(traces).forEach(function (i) { if (traces[i].mesh) traces[i].mesh.visible = false; });
    S.chosen.forEach(function (i, p) {
      if (p > S.pos) return;
      var tr = trace(i);
      if (!tr.mesh) return;
      var upto = p < S.pos ? tr.n : Math.min(k + 1, tr.n);
      tr.mesh.visible = upto >= 2;
      tr.mesh.geometry.setDrawRange(0, Math.max(upto - 1, 0) * SIDES * 6);
      tr.mesh.material.color.setRGB.apply(tr.mesh.material.color, traceColor(i));
    });
  }

  // camera: from the page data (world z up). meshcat's orbit camera turns about the origin
  // of its (y-up) camera frame, so the scene, grid and world axes move to put the view's
  // target there; the world axes stay on the world origin.
  function frameCamera() {
    var c = D.camera, cam = viewer.camera, tg = c.target, pos = c.position;
    var shift = new THREE.Matrix4().makeTranslation(-tg[0], -tg[1], -tg[2]);
    root.matrixAutoUpdate = false;
    root.matrix.copy(shift);
    viewer.set_transform(["Grid"], shift.toArray());
    viewer.set_transform(["Axes"], shift.toArray());
    cam.position.set(pos[0] - tg[0], pos[2] - tg[2], -(pos[1] - tg[1]));
    if (viewer.controls) viewer.controls.update();
    viewer.set_dirty();
  }

  // ---- plots -----------------------------------------------------------------------
  var plots = {};
  function plotWidth() { return Math.max(el("plots").clientWidth - 16, 200); }
  function plotHeight() { return Math.max(Math.floor((window.innerHeight - 190) / 3) - 40, 110); }
  function cursorHook(valueOf) {
    return function (u) {
      var v = valueOf();
      if (v === null || !isFinite(v)) return;
      var x = Math.round(u.valToPos(v, "x", true)), ctx = u.ctx;
      ctx.save();
      ctx.strokeStyle = CURSOR;
      ctx.lineWidth = 2 * (window.devicePixelRatio || 1);
      ctx.beginPath();
      ctx.moveTo(x, u.bbox.top);
      ctx.lineTo(x, u.bbox.top + u.bbox.height);
      ctx.stroke();
      ctx.restore();
      u.ilcCursor = v;
    };
  }
  function make(name, opts, data) {
    if (plots[name]) plots[name].destroy();
    opts.width = plotWidth();
    opts.height = plotHeight();
    opts.cursor = { drag: { x: false, y: false } };
    plots[name] = new uPlot(opts, data, el("plot-" + name));
    return plots[name];
  }
  function jData() {
    var x = [], J = [], tol = [], probe = [], shown = [], cur = S.chosen[S.pos];
    trials.forEach(function (t, i) {
      var j = t.J !== null && t.J > 0 ? t.J : null;
      x.push(i); J.push(j); tol.push(D.tolerance); probe.push(t.probe ? j : null);
      shown.push(i === cur ? j : null);
    });
    return [x, J, tol, probe, shown];
  }
  // a measured J read at a time found by matching the motion says so (trial.MOTION_MARK)
  var MOTION_MARK = "relative to a start found from the motion";
  function jLabel() {
    return trials.some(function (t) { return t && t.fromMotion; }) ? "J (" + MOTION_MARK + ")" : "J";
  }
  function drawJ() {
    var series = [{ label: "trial" },
      { label: jLabel(), stroke: "#333", width: 1.5, points: { show: true, size: 5 } },
      { label: "tolerance", stroke: "#1a9e40", dash: [6, 4], width: 1.5, points: { show: false } },
      { label: "probe", stroke: "transparent", points: { show: true, size: 9, stroke: "#e8a33d", fill: "#e8a33d" } },
      { label: "shown", stroke: "transparent", points: { show: true, size: 11, stroke: CURSOR, fill: "#fff", width: 2 } }];
    make("J", { title: "J per trial (log scale)", scales: { x: { time: false }, y: { distr: 3 } }, legend: { live: false },
                series: series, axes: [{ label: "trial", incrs: [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000] }, { label: jLabel(), size: 60,
                values: function (u, vals) { return vals.map(function (v) { return v === null ? "" : Number(v).toExponential(0); }); } }],
                hooks: { draw: [cursorHook(function () { return S.chosen[S.pos]; })] } }, jData());
  }
  function column(arr, width, col) {
    var out = new Array(NS);
    for (var k = 0; k < NS; k++) { var v = arr[k * width + col]; out[k] = isFinite(v) ? v : null; }
    return out;
  }
  function drawE() {
    var data = [Array.from(tArr)], series = [{ label: "t [s]" }], cur = S.chosen[S.pos];
    S.chosen.forEach(function (i) {
      for (var a = 0; a < M; a++) {
        data.push(column(trials[i].e, M, a));
        series.push({ label: "it " + i + " " + D.axes[a], stroke: AXIS_COLORS[a % 10],
                      width: i === cur ? 2 : 1, dash: i === cur ? undefined : [3, 3],
                      alpha: i === cur ? 1 : 0.55, points: { show: false } });
      }
    });
    make("E", { title: "tracking error e1, iterations " + S.chosen.join(", ") + " [" + D.error_unit + "]",
                scales: { x: { time: false } }, series: series, legend: { show: false },
                axes: [{ label: "t [s]" }, { size: 70 }], hooks: { draw: [cursorHook(function () { return S.t; })] } }, data);
  }
  function drawU() {
    var i = S.chosen[S.pos], data = [Array.from(tArr)], series = [{ label: "t [s]" }];
    for (var j = 0; j < NV; j++) {
      data.push(column(trials[i].u, NV, j));
      series.push({ label: "u " + D.joints[j], stroke: AXIS_COLORS[j % 10], width: 1.5, points: { show: false } });
    }
    (D.limits.u_max || []).forEach(function (lim, j) {
      if (lim === null) return;
      [lim, -lim].forEach(function (v) {
        data.push(new Array(NS).fill(v));
        series.push({ label: "limit " + D.joints[j], stroke: AXIS_COLORS[j % 10], width: 1, dash: [2, 4], points: { show: false } });
      });
    });
    var p = make("U", { title: "command u, iteration " + i + " [N m] (dotted: " + D.limits.label + ")",
                        scales: { x: { time: false }, y: { range: uRange } }, series: series, legend: { show: false },
                        axes: [{ label: "t [s]" }, { size: 70 }], hooks: { draw: [cursorHook(function () { return S.t; })] } }, data);
    return p;
  }
  function uRange(u, lo, hi) {  // the command's own range, with the limits only when near
    var i = S.chosen[S.pos], arr = trials[i].u, m = 0;
    for (var k = 0; k < arr.length; k++) if (isFinite(arr[k])) m = Math.max(m, Math.abs(arr[k]));
    var lims = (D.limits.u_max || []).filter(function (v) { return v !== null; });
    var lim = lims.length ? Math.min.apply(null, lims) : Infinity;
    var top = lim < 3 * m ? Math.max(m, Math.max.apply(null, lims.filter(function (v) { return v < 3 * m; }))) : m;
    top = (top || 1) * 1.08;
    return [-top, top];
  }
  function axisKey() {
    el("axis-key").innerHTML = (D.output === "joint" ? D.joints : D.axes).map(function (n, a) {
      return '<span><i style="background:' + AXIS_COLORS[a % 10] + '"></i>' + escapeHtml(n) + "</span>";
    }).join("");
  }
  function escapeHtml(s) { return String(s).replace(/[&<>"]/g, function (c) { return { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[c]; }); }

  // ---- text ------------------------------------------------------------------------
  var REASONS = { converged: "J fell below the tolerance", max_iterations: "reached stop.max_iterations",
    diverged: "a trial diverged", no_improvement: "J stopped improving (patience)",
    singular: "the task Jacobian became singular", linearization_failed: "the linearization failed",
    numerical_failure: "a numerical failure", robot_failed: "the robot reported a failure",
    refused: "the safety gate refused the next command", interrupted: "interrupted (Ctrl-C or killed)" };
  function statusText() {
    var r = status.stop_reason, n = trials.length;
    if (status.problem) return status.problem;
    if (r === null || r === undefined) return n + " trials; no summary.json yet";
    if (r === "running") {
      if (D.kind === "session") return "session: " + n + " trials recorded, waiting for trial " + n;
      return (LIVE ? "running: " : "not finished: ") + n + " trials so far";
    }
    return "stopped after " + n + " trials: " + r + (REASONS[r] ? " (" + REASONS[r] + ")" : "");
  }
  function verdictText(i) {
    var v = (status.safety || {})[String(i)];
    if (!v) return D.kind === "session" ? "command for trial " + i + ": no safety record" : "";
    var s = v.safety;
    if (!s) return "command for trial " + i + ": " + (v.source || "initial") + ", no safety check";
    if (s.ok && !(s.violations || []).length) return "command for trial " + i + ": safety ok";
    if (s.ok) return "command for trial " + i + ": clipped: " + (s.clipped || []).join("; ");
    return "command for trial " + i + ": REFUSED: " + (s.violations || []).map(function (x) { return x.text; }).join("; ");
  }
  function updateText(k) {
    var t = current();
    el("clock").textContent = "t = " + S.t.toFixed(2) + " / " + D.T.toFixed(2) + " s";
    el("shown").textContent = "iteration " + t.index + " (J = " + fmt(t.J) + (t.diverged ? ", diverged" : "") +
      (t.phase && t.phase !== "tracking" ? ", " + t.phase : "") + ")";
    el("play").textContent = S.playing ? "❚❚ pause" : "▶ play";
    el("time").value = Math.round(1000 * S.t / D.T);
    el("status").textContent = statusText();
    el("verdict").textContent = verdictText(t.index);
  }
  function iterationList() {
    var box = el("iterations"), html = [];
    trials.forEach(function (t, i) {
      var on = S.chosen.indexOf(i) >= 0;
      html.push('<label title="J = ' + fmt(t.J) + '"><input type="checkbox" data-i="' + i + '"' + (on ? " checked" : "") +
                ">" + i + (t.probe ? "p" : "") + "</label>");
    });
    box.innerHTML = html.join("");
  }

  // ---- one frame -------------------------------------------------------------------
  function render() {
    var t = current(), k = sampleAt(S.t);
    resolution();
    pose(robot, t.q, k * NQ);
    if (ghost) pose(ghost, ref.q, k * NQ);
    var kk = Math.min(k, Math.max(t.finite - 1, 0));
    marker.position.set(t.path[kk * 3], t.path[kk * 3 + 1], t.path[kk * 3 + 2]);
    drawTraces(k);
    viewer.set_dirty();
    Object.keys(plots).forEach(function (n) { plots[n].redraw(false, false); });
    updateText(k);
  }
  function choose(list) {
    var seen = {}, c = [];
    list.forEach(function (i) { i = Number(i); if (trials[i] && !seen[i]) { seen[i] = 1; c.push(i); } });
    if (!c.length) c = [lastIndex()];
    c.sort(function (a, b) { return a - b; });
    var was = S.chosen[S.pos];
    S.chosen = c;
    S.pos = Math.max(c.indexOf(was), 0);
    iterationList(); drawE(); drawU(); drawJ(); render();
  }
  function showPos(p) {
    S.pos = ((p % S.chosen.length) + S.chosen.length) % S.chosen.length;
    S.t = 0;
    S.holdUntil = 0;
    drawE(); drawU(); drawJ(); render();
  }
  // Playback draws a frame only every `drawEvery` ms: on a software renderer (a frame of
  // 100+ ms) drawing every frame would starve everything else, polling included.
  var last = null, lastDraw = 0, drew = false, frameMs = 16, drawEvery = 0;
  function tick(now) {
    requestAnimationFrame(tick);
    if (last === null) { last = now; requestAnimationFrame(function () { times.firstFrame = performance.now(); }); }
    if (drew) { frameMs = 0.8 * frameMs + 0.2 * (now - last); drawEvery = frameMs > 40 ? Math.min(2.5 * frameMs, 400) : 0; }
    var dt = Math.min((now - last) / 1000, 0.5);
    last = now;
    drew = false;
    if (!S.playing) return;
    if (S.holdUntil) {
      if (now < S.holdUntil) return;
      S.holdUntil = 0;
      if (S.chosen.length > 1) { showPos(S.pos + 1); return; }
      S.t = 0;
    } else {
      S.t += dt * S.speed;
      if (S.t >= D.T) { S.t = D.T; S.holdUntil = now + 1000 * HOLD_S; }
    }
    if (now - lastDraw < drawEvery && !S.holdUntil) return;
    lastDraw = now;
    drew = true;
    render();
  }

  // ---- controls --------------------------------------------------------------------
  el("play").onclick = function () { S.playing = !S.playing; S.holdUntil = 0; if (S.playing && S.t >= D.T) S.t = 0; render(); };
  el("time").oninput = function () { S.playing = false; S.t = D.T * this.value / 1000; render(); };
  el("speed").onchange = function () { S.speed = Number(this.value); };
  el("prev").onclick = function () { showPos(S.pos - 1); };
  el("next").onclick = function () { showPos(S.pos + 1); };
  el("iterations").onchange = function (ev) {
    var boxes = this.querySelectorAll("input:checked");
    S.follow = false;
    el("follow").checked = false;
    choose(Array.prototype.map.call(boxes, function (b) { return b.dataset.i; }));
  };
  el("preset").onchange = function () {
    var v = this.value, n = lastIndex(), best = 0;
    trials.forEach(function (t, i) { if (t.J !== null && (trials[best].J === null || t.J < trials[best].J)) best = i; });
    if (v === "first,last") choose([0, n]);
    else if (v === "all") choose(trials.map(function (t, i) { return i; }));
    else if (v === "best") choose([0, best]);
    else if (v === "last") choose([n]);
    this.value = "";
  };
  el("follow").onchange = function () { S.follow = this.checked; if (S.follow) choose([0, lastIndex()]); };
  if (!LIVE) el("follow-box").style.display = "none";
  if (D.initial) { S.follow = false; el("follow").checked = false; }
  (function () {  // the initial speed among the choices
    var sel = el("speed"), v = String(S.speed), found = false;
    Array.prototype.forEach.call(sel.options, function (o) { if (o.value === v) { o.selected = true; found = true; } });
    if (!found) { var o = document.createElement("option"); o.text = v; o.selected = true; sel.add(o); }
  })();
  window.addEventListener("resize", function () {
    Object.keys(plots).forEach(function (n) { plots[n].setSize({ width: plotWidth(), height: plotHeight() }); });
  });

  // ---- live ------------------------------------------------------------------------
  // Long polling, one request at a time: the server answers when there is news (or after a
  // while with none); the next request follows POLL_MS later. An answer with nothing new
  // only refreshes the status line (no redraw).
  function poll() {
    var asked = performance.now();
    fetch("poll?after=" + lastIndex() + "&reason=" + encodeURIComponent(JSON.stringify(status.stop_reason === undefined ? null : status.stop_reason)), { cache: "no-store" }).then(function (r) { return r.json(); })
      .then(function (data) {
        var grew = false, got = performance.now();
        setTimeout(poll, LIVE.poll_ms);
        data.trials.forEach(function (t) { if (!trials[t.index]) { trials[t.index] = decode(t); grew = true; } });
        status = data.status || status;
        el("live").textContent = "live: polled " + new Date().toLocaleTimeString();
        if (!grew) { el("status").textContent = statusText(); el("verdict").textContent = verdictText(current().index); return; }
        if (S.follow) {
          S.chosen = [0, lastIndex()].filter(function (v, i, a) { return a.indexOf(v) === i; });
          S.pos = S.chosen.length - 1; S.t = 0; S.holdUntil = 0;
        }
        iterationList(); drawJ(); drawE(); drawU();
        render();
        var now = performance.now();
        data.trials.forEach(function (t) { trials[t.index].shown = now; trials[t.index].timing = [asked, got, now]; });
      }, function () {
        el("live").textContent = "live: the server is gone (run `ilc-pin view` again)";
        setTimeout(poll, 4 * LIVE.poll_ms);
      });
  }

  // ---- start -----------------------------------------------------------------------
  el("title").textContent = D.run + ": " + D.robot + " (" + D.kind + ", " + D.output + " space, traced frame " + D.frame + ")";
  el("legend-ghost").style.display = ghost ? "" : "none";
  el("legend-trace").style.background = "linear-gradient(90deg," + hex(TRACE_FIRST) + "," + hex(TRACE_LAST) + ")";
  times.scene = performance.now();
  axisKey();
  frameCamera();
  iterationList();
  drawJ(); drawE(); drawU();
  render();
  times.plots = performance.now();
  S.playing = true;
  requestAnimationFrame(tick);
  if (LIVE) setTimeout(poll, LIVE.poll_ms);

  window.ilcViewer = {
    ready: true, readyAt: performance.now(), data: D, plots: plots,
    state: function () { var t = current(); return { iteration: t.index, t: S.t, sample: sampleAt(S.t), playing: S.playing,
      speed: S.speed, chosen: S.chosen.slice(), trials: trials.length, status: statusText() }; },
    seek: function (t) { S.playing = false; S.holdUntil = 0; S.t = Math.min(Math.max(t, 0), D.T); render(); },
    show: function (i) { var p = S.chosen.indexOf(i); if (p < 0) choose(S.chosen.concat([i])); showPos(S.chosen.indexOf(i)); },
    choose: choose, pause: function () { S.playing = false; render(); },
    arrivals: function () { return trials.map(function (t) { return t.arrived; }); },
    frameInfo: function () { return [frameMs, drawEvery]; },
    trialTiming: function (i) { return trials[i] && trials[i].timing ? trials[i].timing.map(function (x) { return (performance.timeOrigin + x) / 1000; }) : null; },
    shownAt: function (i) { return trials[i] && trials[i].shown ? performance.timeOrigin + trials[i].shown : null; },
    partPoses: function () { robot.group.updateMatrixWorld(true); return robot.nodes.map(function (n) { return n.matrix.toArray(); }); },
    ghostPoses: function () { if (!ghost) return null; ghost.group.updateMatrixWorld(true); return ghost.nodes.map(function (n) { return n.matrix.toArray(); }); },
    marker: function () { return marker.position.toArray(); },
    traceDrawn: function (i) { var tr = traces[i]; return tr && tr.mesh && tr.mesh.visible ? tr.mesh.geometry.drawRange.count / (SIDES * 6) + 1 : 0; },
    setVisible: function (what, v) { ({ robot: robot.group, ghost: ghost && ghost.group, reference: refGroup, marker: marker })[what].visible = v; viewer.set_dirty(); }
  };
  document.body.dataset.ready = "1";
})();
