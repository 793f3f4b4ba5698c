// One learning trial of a torque-driven plant in C++: the per-sample loop of
// ilc_pin.trial.TrialRunner._simulate with the RK4 step of ilc_pin.plant.TorquePlant.step.
//
//   u_k   = c_k - K x_k,  x_k = [q_k; v_k]     (c = u_ff + K r precomputed by the caller)
//   u_k  <- clip(u_k, -u_limit, u_limit)        (when a limit is given)
//   x_{k+1} = RK4(x_k, u_k, dt),  v_dot = aba(q, v, u - F v),  q_dot = v
//             (or `substeps` RK4 steps of dt / substeps, as TorquePlant.step)
//
// The model is the pinocchio::Model held by the Python pin.Model (shared boost.python
// registry), and aba is the instantiation compiled into libpinocchio_default, the same code
// pin.aba runs. The stage formulas and the order of every floating-point operation follow
// the Python step, so the two paths agree to rounding (bit for bit without feedback).
// Only Euclidean models (nq == nv): the caller checks.

#include <boost/python.hpp>

#include <cmath>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "pinocchio/algorithm/aba.hpp"

#include "arrays.hpp"

using namespace ilc_pin_fast;
using Vec = Eigen::VectorXd;
using ConstRef = Eigen::Ref<const Vec>;

namespace {

// |x_i| < limit for every i; false for NaN (as numpy's `abs(x).max() < limit`).
bool inside(const double *x, Eigen::Index n, double limit)
{
  for (Eigen::Index i = 0; i < n; ++i)
    if (!(std::abs(x[i]) < limit))
      return false;
  return true;
}

bool finite(const double *x, Eigen::Index n)
{
  for (Eigen::Index i = 0; i < n; ++i)
    if (!std::isfinite(x[i]))
      return false;
  return true;
}

struct Term
{
  Eigen::Index row, col;
  double gain;
};

} // namespace

// Fills q_out (N+1, nq), v_out (N+1, nv) and u_out (N, nv, the input after saturation) in
// place; u_out rows after a detected divergence are left as the caller initialised them.
// Returns (steps, diverged): steps = inputs applied (N unless stopped early), diverged as
// the Python loop returns it (stopped early, or the final state check failed).
bp::tuple rollout_into(
  const pinocchio::Model &model, const bp::object &q0_obj, const bp::object &v0_obj,
  const bp::object &c_obj, const bp::object &K_obj, const bp::object &damping_obj,
  const bp::object &u_limit_obj, double dt, double state_limit, long check_every,
  const bp::object &q_obj, const bp::object &v_obj, const bp::object &u_obj, long substeps)
{
  const Eigen::Index nq = model.nq, nv = model.nv;
  if (nq != nv)
    raise(PyExc_ValueError, "rollout needs a Euclidean model (nq == nv)");
  if (check_every < 1)
    raise(PyExc_ValueError, "check_every must be >= 1");
  if (substeps < 1)
    raise(PyExc_ValueError, "substeps must be >= 1");
  const Py_ssize_t N = bp::len(c_obj);
  const Array q0(q0_obj, "q0", {nq}, false), v0(v0_obj, "v0", {nv}, false);
  const Array c(c_obj, "c", {N, nv}, false), K(K_obj, "K", {nv, 2 * nv}, false);
  const Array F(damping_obj, "damping", {nv}, false);
  const Array q_out(q_obj, "q", {N + 1, nq}, true), v_out(v_obj, "v", {N + 1, nv}, true);
  const Array u_out(u_obj, "u", {N, nv}, true);
  const bool clip = !u_limit_obj.is_none();
  Vec limit = Vec::Constant(nv, std::numeric_limits<double>::infinity());
  if (clip)
    limit = Eigen::Map<const Vec>(Array(u_limit_obj, "u_limit", {nv}, false).data(), nv);

  // Zero gains are skipped, not multiplied: 0 * inf would turn a recorded input into NaN
  // where the Python feedback laws (which never read those coordinates) keep it finite.
  std::vector<Term> terms;
  for (Eigen::Index i = 0; i < nv; ++i)
    for (Eigen::Index j = 0; j < 2 * nv; ++j)
      if (K.data()[i * 2 * nv + j] != 0.0)
        terms.push_back({i, j, K.data()[i * 2 * nv + j]});

  pinocchio::Data data(model);
  const double *Fv = F.data();
  Vec q = Eigen::Map<const Vec>(q0.data(), nq), v = Eigen::Map<const Vec>(v0.data(), nv);
  Vec u(nv), tau(nv), a1(nv), a2(nv), a3(nv), a4(nv), q2(nv), q3(nv), q4(nv), v2(nv), v3(nv),
    v4(nv), x(2 * nv);
  // each sample: `substeps` RK4 steps of dt / substeps, u held (stiff URDF friction)
  const double h = substeps == 1 ? dt : dt / static_cast<double>(substeps);
  const double h2 = 0.5 * h, hh2 = h2 * h2, hh6 = h * h / 6.0, h6 = h / 6.0;

  // a = aba(q, v, u - F v)
  auto accel = [&](const Vec &qs, const Vec &vs, Vec &a) {
    for (Eigen::Index i = 0; i < nv; ++i)
      tau[i] = u[i] - Fv[i] * vs[i];
    const ConstRef rq(qs), rv(vs), rt(tau);
    a = pinocchio::aba(model, data, rq, rv, rt);
  };

  std::copy(q.data(), q.data() + nq, q_out.data());
  std::copy(v.data(), v.data() + nv, v_out.data());
  Py_ssize_t steps = N;
  bool diverged = false;
  {
    NoGil no_gil;
    for (Py_ssize_t k = 0; k < N; ++k)
    {
      x << q, v;
      for (Eigen::Index i = 0; i < nv; ++i)
        u[i] = c.data()[k * nv + i];
      for (const Term &t : terms)
        u[t.row] -= t.gain * x[t.col];
      if (clip)
        for (Eigen::Index i = 0; i < nv; ++i) // NaN passes through, as np.minimum/maximum
          u[i] = u[i] < -limit[i] ? -limit[i] : (u[i] > limit[i] ? limit[i] : u[i]);
      std::copy(u.data(), u.data() + nv, u_out.data() + k * nv);

      for (long s = 0; s < substeps; ++s)
      {
        accel(q, v, a1);
        for (Eigen::Index i = 0; i < nv; ++i)
        {
          v2[i] = v[i] + h2 * a1[i];
          q2[i] = q[i] + h2 * v[i];
        }
        accel(q2, v2, a2);
        for (Eigen::Index i = 0; i < nv; ++i)
        {
          v3[i] = v[i] + h2 * a2[i];
          q3[i] = q2[i] + hh2 * a1[i];
        }
        accel(q3, v3, a3);
        for (Eigen::Index i = 0; i < nv; ++i)
        {
          v4[i] = v[i] + h * a3[i];
          q4[i] = q[i] + h * v3[i];
        }
        accel(q4, v4, a4);
        for (Eigen::Index i = 0; i < nv; ++i)
        {
          q[i] = q[i] + h * v[i] + hh6 * (a1[i] + a2[i] + a3[i]);
          v[i] = v[i] + h6 * (a1[i] + a4[i] + 2.0 * (a2[i] + a3[i]));
        }
      }
      double *qk = q_out.data() + (k + 1) * nq, *vk = v_out.data() + (k + 1) * nv;
      std::copy(q.data(), q.data() + nq, qk);
      std::copy(v.data(), v.data() + nv, vk);
      if (k % check_every == 0 && !(inside(vk, nv, state_limit) && inside(qk, nq, state_limit)))
      {
        std::fill(qk, q_out.data() + (N + 1) * nq, std::numeric_limits<double>::quiet_NaN());
        std::fill(vk, v_out.data() + (N + 1) * nv, std::numeric_limits<double>::quiet_NaN());
        steps = k + 1;
        diverged = true;
        break;
      }
    }
    if (!diverged)
      diverged = !(finite(q_out.data() + N * nq, nq) && finite(v_out.data() + N * nv, nv)
                   && inside(v_out.data(), (N + 1) * nv, state_limit));
  }
  return bp::make_tuple(steps, diverged);
}

BOOST_PYTHON_MODULE(_rollout)
{
  bp::def(
    "rollout_into", &rollout_into,
    (bp::arg("model"), "q0", "v0", "c", "K", "damping", "u_limit", "dt", "state_limit",
     "check_every", "q", "v", "u", bp::arg("substeps") = 1),
    "Simulate one trial into preallocated arrays; returns (steps, diverged).");
}
