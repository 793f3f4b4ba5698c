// The norm-optimal update's two loops in C++: the RK4 step Jacobians along a trial
// (ilc_pin.learning.linearization.Linearizer._rk4_jacobians) and the Riccati sweep
// (ilc_pin.learning.norm_optimal.solve_riccati). The Python functions are the reference;
// these follow the same formulas in the same order, so the two agree to rounding.
//
// step_jacobians_into: for every sample k, d x_{k+1} / d (x_k, u_k) of `substeps` classical
// RK4 steps of h = dt / substeps of q_dot = v, v_dot = aba(q, v, u - F v), u held; the
// chain rule through the four stages with Pinocchio's analytical ABA derivatives (the
// instantiation in libpinocchio_default, the code pin.computeABADerivatives runs).
// Only Euclidean models (nq == nv): the caller checks.

#include "arrays.hpp"

#include <algorithm>
#include <thread>

#include "pinocchio/algorithm/aba-derivatives.hpp"

#include <Eigen/Cholesky>

using namespace ilc_pin_fast;
using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ConstRef = Eigen::Ref<const Vec>;

namespace {

// The step Jacobians of samples [begin, end), each thread with its own pinocchio::Data.
void jacobians_range(const pinocchio::Model &model, const double *q_in, const double *v_in,
                     const double *u_in, const double *F, double dt, long substeps,
                     double *A_out, double *B_out, Py_ssize_t begin, Py_ssize_t end)
{
  const Eigen::Index nv = model.nv, nz = 3 * nv;
  pinocchio::Data data(model);
  const double h = dt / static_cast<double>(substeps);
  const double cs[3] = {0.5, 0.5, 1.0}, ws[4] = {1.0, 2.0, 2.0, 1.0};
  Vec q(nv), v(nv), u(nv), qs(nv), vs(nv), tau(nv), a(nv), step_q(nv), step_v(nv);
  Mat Jq(nv, nz), Jv(nv, nz), dqs(nv, nz), dvs(nv, nz), dk_v(nv, nz), sum_q(nv, nz),
    sum_v(nv, nz), a_v(nv, nv), Minv(nv, nv);
  for (Py_ssize_t k = begin; k < end; ++k)
  {
    q = Eigen::Map<const Vec>(q_in + k * nv, nv);
    v = Eigen::Map<const Vec>(v_in + k * nv, nv);
    u = Eigen::Map<const Vec>(u_in + k * nv, nv);
    Jq.setZero();
    Jv.setZero();
    Jq.leftCols(nv).setIdentity();
    Jv.middleCols(nv, nv).setIdentity();
    for (long sub = 0; sub < substeps; ++sub)
    {
      qs = q;
      vs = v;
      dqs = Jq;
      dvs = Jv;
      sum_q.setZero();
      sum_v.setZero();
      step_q.setZero();
      step_v.setZero();
      for (int s = 0; s < 4; ++s)
      {
        for (Eigen::Index i = 0; i < nv; ++i)
          tau[i] = u[i] - F[i] * vs[i];
        const ConstRef rq(qs), rv(vs), rt(tau);
        pinocchio::computeABADerivatives(model, data, rq, rv, rt);
        a = data.ddq;
        Minv = data.Minv;
        Minv.triangularView<Eigen::StrictlyLower>() = Minv.transpose();
        a_v = data.ddq_dv;
        for (Eigen::Index j = 0; j < nv; ++j) // d/dv of -F v: a_v -= Minv diag(F)
          a_v.col(j) -= Minv.col(j) * F[j];
        // dk_q = dvs;  dk_v = a_q dqs + a_v dvs + Minv [0 0 I]
        dk_v.noalias() = data.ddq_dq * dqs;
        dk_v.noalias() += a_v * dvs;
        dk_v.rightCols(nv) += Minv;
        sum_q += ws[s] * dvs;
        sum_v += ws[s] * dk_v;
        step_q += ws[s] * vs;
        step_v += ws[s] * a;
        if (s < 3)
        { // next stage x + c h k_s; q uses this stage's velocity, so update q first
          const double ch = cs[s] * h;
          qs = q + ch * vs;
          vs = v + ch * a;
          dqs = Jq + ch * dvs; // dk_q = dvs (this stage's)
          dvs = Jv + ch * dk_v;
        }
      }
      Jq += (h / 6.0) * sum_q;
      Jv += (h / 6.0) * sum_v;
      if (sub + 1 < substeps)
      {
        q += (h / 6.0) * step_q;
        v += (h / 6.0) * step_v;
      }
    }
    Eigen::Map<RowMat> A(A_out + k * 2 * nv * 2 * nv, 2 * nv, 2 * nv);
    Eigen::Map<RowMat> B(B_out + k * 2 * nv * nv, 2 * nv, nv);
    A.topRows(nv) = Jq.leftCols(2 * nv);
    A.bottomRows(nv) = Jv.leftCols(2 * nv);
    B.topRows(nv) = Jq.rightCols(nv);
    B.bottomRows(nv) = Jv.rightCols(nv);
  }
}

} // namespace

// Fills A (N, 2nv, 2nv) and B (N, 2nv, nv) with the step Jacobians at q, v, u (N, nv).
// threads > 1 splits the samples (they are independent) over that many threads.
void step_jacobians_into(const pinocchio::Model &model, const bp::object &q_obj,
                         const bp::object &v_obj, const bp::object &u_obj,
                         const bp::object &damping_obj, double dt, long substeps,
                         long threads, const bp::object &A_obj, const bp::object &B_obj)
{
  const Eigen::Index nv = model.nv;
  if (model.nq != nv)
    raise(PyExc_ValueError, "step_jacobians_into needs a Euclidean model (nq == nv)");
  if (substeps < 1 || threads < 1)
    raise(PyExc_ValueError, "substeps and threads must be >= 1");
  const Py_ssize_t N = bp::len(u_obj);
  const Array q(q_obj, "q", {N, nv}, false), v(v_obj, "v", {N, nv}, false);
  const Array u(u_obj, "u", {N, nv}, false), F(damping_obj, "damping", {nv}, false);
  const Array A(A_obj, "A", {N, 2 * nv, 2 * nv}, true), B(B_obj, "B", {N, 2 * nv, nv}, true);
  NoGil no_gil;
  const Py_ssize_t n_threads = std::max<Py_ssize_t>(1, std::min<Py_ssize_t>(threads, N));
  if (n_threads == 1)
  {
    jacobians_range(model, q.data(), v.data(), u.data(), F.data(), dt, substeps, A.data(),
                    B.data(), 0, N);
    return;
  }
  std::vector<std::thread> pool;
  for (Py_ssize_t t = 0; t < n_threads; ++t)
    pool.emplace_back(jacobians_range, std::cref(model), q.data(), v.data(), u.data(),
                      F.data(), dt, substeps, A.data(), B.data(), N * t / n_threads,
                      N * (t + 1) / n_threads);
  for (std::thread &th : pool)
    th.join();
}

// The Riccati sweep of solve_riccati in two parts (norm_optimal.riccati_gains_python and
// riccati_apply_python are the reference). With H_k = R + S + B_k^T P_{k+1} B_k = L_k L_k^T:
//   gains: P_N = C_N^T Q C_N; per k = N-1..0: W_k = L_k^-1 B_k^T P_{k+1} A_k,
//          K_k = L_k^-T W_k, P_k = C_k^T Q C_k + A_k^T P_{k+1} A_k - W_k^T W_k.
//   apply: s_N = -C_N^T Q e_N; b_k = B_k^T s_{k+1} + S u_k, k_k = H_k^-1 b_k,
//          s_k = -C_k^T Q e_k + A_k^T s_{k+1} - K_k^T b_k; then du_k = -K_k dx_k - k_k,
//          dx_{k+1} = A_k dx_k + B_k du_k from dx_0 = 0.
// The gains depend only on the linearization and the weights; apply is O(N nx (nx + nv)).

// gains: K (N, nv, nx) and the lower Cholesky factor L (N, nv, nv) of H_k, from
// A (N, nx, nx), B (N, nx, nv), C (N+1, ny, nx), Q (ny, ny), R, S (nv, nv).
void riccati_gains_into(const bp::object &A_obj, const bp::object &B_obj,
                        const bp::object &C_obj, const bp::object &Q_obj,
                        const bp::object &R_obj, const bp::object &S_obj,
                        const bp::object &K_obj, const bp::object &L_obj)
{
  const Py_ssize_t N = bp::len(A_obj);
  if (N < 1)
    raise(PyExc_ValueError, "riccati_gains_into needs at least one sample");
  const Py_ssize_t nv = bp::len(R_obj), ny = bp::len(Q_obj), nx = bp::len(A_obj[0]);
  const Array A(A_obj, "A", {N, nx, nx}, false), B(B_obj, "B", {N, nx, nv}, false);
  const Array C(C_obj, "C", {N + 1, ny, nx}, false), Q(Q_obj, "Q", {ny, ny}, false);
  const Array R(R_obj, "R", {nv, nv}, false), S(S_obj, "S", {nv, nv}, false);
  const Array K(K_obj, "K", {N, nv, nx}, true), L(L_obj, "L", {N, nv, nv}, true);
  NoGil no_gil;
  using Map = Eigen::Map<const RowMat>;
  const Map Qm(Q.data(), ny, ny);
  const Mat RS = Map(R.data(), nv, nv) + Map(S.data(), nv, nv);
  Mat P(nx, nx), AtP(nx, nx), PB(nx, nv), W(nv, nx), H(nv, nv), CtQ(nx, ny);
  Eigen::LLT<Mat> llt(nv);
  auto CtQC = [&](Py_ssize_t k, Mat &out) {
    const Map Ck(C.data() + k * ny * nx, ny, nx);
    CtQ.noalias() = Ck.transpose() * Qm;
    out.noalias() = CtQ * Ck;
  };
  CtQC(N, P);
  for (Py_ssize_t k = N - 1; k >= 0; --k)
  {
    const Map Ak(A.data() + k * nx * nx, nx, nx), Bk(B.data() + k * nx * nv, nx, nv);
    PB.noalias() = P * Bk;
    H = RS;
    H.noalias() += Bk.transpose() * PB;
    llt.compute(H);
    W.noalias() = PB.transpose() * Ak;
    llt.matrixL().solveInPlace(W);
    Eigen::Map<RowMat> Kk(K.data() + k * nv * nx, nv, nx), Lk(L.data() + k * nv * nv, nv, nv);
    Lk = llt.matrixL();
    Kk = llt.matrixU().solve(W);
    if (k)
    {
      AtP.noalias() = Ak.transpose() * P;
      CtQC(k, P);
      P.noalias() += AtP * Ak;
      P.noalias() -= W.transpose() * W;
      AtP = P.transpose(); // symmetric up to rounding: keep it exactly symmetric
      P = 0.5 * (P + AtP);
    }
  }
}

// apply: du (N, nv) from the linearization, Q, S, the gains K, L of riccati_gains_into,
// the errors e = e_1..e_N (N, ny) and the current feedforward u (N, nv).
void riccati_apply_into(const bp::object &A_obj, const bp::object &B_obj,
                        const bp::object &C_obj, const bp::object &Q_obj,
                        const bp::object &S_obj, const bp::object &K_obj,
                        const bp::object &L_obj, const bp::object &e_obj,
                        const bp::object &u_obj, const bp::object &du_obj)
{
  const Py_ssize_t N = bp::len(A_obj);
  if (N < 1)
    raise(PyExc_ValueError, "riccati_apply_into needs at least one sample");
  const Py_ssize_t nv = bp::len(S_obj), ny = bp::len(Q_obj), nx = bp::len(A_obj[0]);
  const Array A(A_obj, "A", {N, nx, nx}, false), B(B_obj, "B", {N, nx, nv}, false);
  const Array C(C_obj, "C", {N + 1, ny, nx}, false), Q(Q_obj, "Q", {ny, ny}, false);
  const Array S(S_obj, "S", {nv, nv}, false);
  const Array K(K_obj, "K", {N, nv, nx}, false), L(L_obj, "L", {N, nv, nv}, false);
  const Array e(e_obj, "e", {N, ny}, false), u(u_obj, "u", {N, nv}, false);
  const Array du(du_obj, "du", {N, nv}, true);
  NoGil no_gil;
  using Map = Eigen::Map<const RowMat>;
  using VMap = Eigen::Map<const Vec>;
  const Map Qm(Q.data(), ny, ny), Sm(S.data(), nv, nv);
  auto Ak = [&](Py_ssize_t k) { return Map(A.data() + k * nx * nx, nx, nx); };
  auto Bk = [&](Py_ssize_t k) { return Map(B.data() + k * nx * nv, nx, nv); };
  auto Kk = [&](Py_ssize_t k) { return Map(K.data() + k * nv * nx, nv, nx); };
  Vec s(nx), s_next(nx), Qe(ny), b(nv), y(nv), dx(nx), dx_next(nx);
  // -C_k^T Q e_k, e_k in row k - 1
  auto cost = [&](Py_ssize_t k, Vec &out) {
    Qe.noalias() = Qm * VMap(e.data() + (k - 1) * ny, ny);
    out.noalias() = -(Map(C.data() + k * ny * nx, ny, nx).transpose() * Qe);
  };
  Eigen::Map<RowMat> kk(du.data(), N, nv); // k_k first, overwritten by du_k below
  cost(N, s);
  for (Py_ssize_t k = N - 1; k >= 0; --k)
  {
    b.noalias() = Bk(k).transpose() * s;
    b.noalias() += Sm * VMap(u.data() + k * nv, nv);
    const Map Lk(L.data() + k * nv * nv, nv, nv);
    y = b;
    Lk.triangularView<Eigen::Lower>().solveInPlace(y);
    Lk.transpose().triangularView<Eigen::Upper>().solveInPlace(y);
    kk.row(k) = y.transpose();
    if (k)
    {
      cost(k, s_next);
      s_next.noalias() += Ak(k).transpose() * s;
      s_next.noalias() -= Kk(k).transpose() * b;
      s.swap(s_next);
    }
  }
  dx.setZero();
  for (Py_ssize_t k = 0; k < N; ++k)
  {
    Eigen::Map<Vec> step(du.data() + k * nv, nv);
    step = -step; // -k_k
    step.noalias() -= Kk(k) * dx;
    dx_next.noalias() = Ak(k) * dx;
    dx_next.noalias() += Bk(k) * step;
    dx.swap(dx_next);
  }
}

// lq: the time-varying affine LQ problem of ilc_pin.learning.lq.lq_python (the same
// recursion in the same order): A (N, n, n), B (N, n, m), c (N, n), H (N, n+m, n+m),
// h (N, n+m), H_N (n, n), h_N (n) -> states x_1..x_N (N, n) and inputs w (N, m).
void lq_into(const bp::object &A_obj, const bp::object &B_obj, const bp::object &c_obj,
             const bp::object &H_obj, const bp::object &h_obj, const bp::object &HN_obj,
             const bp::object &hN_obj, const bp::object &x_obj, const bp::object &w_obj)
{
  const Py_ssize_t N = bp::len(B_obj);
  if (N < 1)
    raise(PyExc_ValueError, "lq_into needs at least one sample");
  const Py_ssize_t n = bp::len(B_obj[0]), m = bp::len(B_obj[0][0]), z = n + m;
  const Array A(A_obj, "A", {N, n, n}, false), B(B_obj, "B", {N, n, m}, false);
  const Array c(c_obj, "c", {N, n}, false), H(H_obj, "H", {N, z, z}, false);
  const Array h(h_obj, "h", {N, z}, false), HN(HN_obj, "H_N", {n, n}, false);
  const Array hN(hN_obj, "h_N", {n}, false);
  const Array x(x_obj, "x", {N, n}, true), w(w_obj, "w", {N, m}, true);
  bool ok = true;
  {
    NoGil no_gil;
    using Map = Eigen::Map<const RowMat>;
    using VMap = Eigen::Map<const Vec>;
    std::vector<Mat> K(N);
    std::vector<Vec> kff(N);
    Mat P = Map(HN.data(), n, n), PA(n, n), PB(n, m), Qxx(n, n), Qwx(m, n), Qww(m, m);
    Vec p = VMap(hN.data(), n), pc(n), qw(m);
    for (Py_ssize_t k = N - 1; k >= 0 && ok; --k)
    {
      const Map Ak(A.data() + k * n * n, n, n), Bk(B.data() + k * n * m, n, m);
      const Map Hk(H.data() + k * z * z, z, z);
      const VMap hk(h.data() + k * z, z), ck(c.data() + k * n, n);
      PA.noalias() = P * Ak;
      PB.noalias() = P * Bk;
      pc = p;
      pc.noalias() += P * ck;
      Qxx = Hk.topLeftCorner(n, n);
      Qxx.noalias() += Ak.transpose() * PA;
      Qwx = Hk.bottomLeftCorner(m, n);
      Qwx.noalias() += Bk.transpose() * PA;
      Qww = Hk.bottomRightCorner(m, m);
      Qww.noalias() += Bk.transpose() * PB;
      qw = hk.tail(m);
      qw.noalias() += Bk.transpose() * pc;
      Eigen::LLT<Mat> llt(Qww);
      if (llt.info() != Eigen::Success)
      {
        ok = false;
        break;
      }
      K[k] = -llt.solve(Qwx);
      kff[k] = -llt.solve(qw);
      P = Qxx;
      P.noalias() += Qwx.transpose() * K[k];
      P = 0.5 * (P + P.transpose()).eval();
      Vec p_next = hk.head(n);
      p_next.noalias() += Ak.transpose() * pc;
      p_next.noalias() += Qwx.transpose() * kff[k];
      p = p_next;
    }
    if (ok)
    {
      Vec xk = Vec::Zero(n), wk(m), xn(n);
      for (Py_ssize_t k = 0; k < N; ++k)
      {
        const Map Ak(A.data() + k * n * n, n, n), Bk(B.data() + k * n * m, n, m);
        wk = kff[k];
        wk.noalias() += K[k] * xk;
        xn = VMap(c.data() + k * n, n);
        xn.noalias() += Ak * xk;
        xn.noalias() += Bk * wk;
        xk = xn;
        Eigen::Map<Vec>(w.data() + k * m, m) = wk;
        Eigen::Map<Vec>(x.data() + k * n, n) = xk;
      }
    }
  }
  if (!ok)
    raise(PyExc_ArithmeticError, "lq_into: a Qww is not positive definite");
}

// box_lq: one step of the constrained update's active-set method
// (ilc_pin.learning.active_set.ActiveSet.equality_qp_python is the reference): the QP with
// some of the applied inputs a_k fixed, as the LQ problem in (x_k, w_k), x_k = dx_k or
// (dx_k, a_{k-1}) with a rate bound (nr = nv), solved by the Riccati recursion, and the
// gradient of the cost in the inputs a taken as independent (the multipliers' right-hand
// side), from the costates lam_{k+1} = dV_{k+1}/d dx_{k+1} of the recursion's value
// function (the free inputs are optimal: the envelope theorem).
//   a_kj = free_kj w_kj + chain_kj a_{k-1,j} + f_kj;  du_k = Pinv (a_k - Kf_k dx_k);
//   dx_{k+1} = Acl_k dx_k + BP_k a_k;  cost: sum 1/2 du^T RS du + su_k^T du_k
//   + sum_{k>=1} 1/2 dx_k^T CQC_k dx_k + qx_{k-1}^T dx_k (k = 1..N), and 1/2 w_kj^2 where
//   a_kj is fixed (w_kj has no effect there and is held at 0).
// Acl (N, nx, nx), BP (N, nx, nv), Kf (N, nv, nx) (Kf_0 = 0), Pinv, RS (nv, nv),
// CQC (N+1, nx, nx), su (N, nv), qx (N, nx), masks = (free, chain, f) (3, N, nv) -> out
// (4, N, max(nx, nv)): dx_1..dx_N, a, du and g = d cost / d a, each in its rows' first
// nx or nv columns. work (N (m n + m + n n + n)) keeps the recursion's gains and
// cost-to-go between calls: a call with start < N - 1 recomputes only stages 0..start and
// takes the later ones from the last call, whose inputs must then equal this call's there.
//
// And the rollout of the linearization: dx_{k+1} = A_k dx_k + B_k du_k from dx_0 = 0.
void lin_rollout_into(const bp::object &A_obj, const bp::object &B_obj,
                      const bp::object &du_obj, const bp::object &dx_obj)
{
  const Py_ssize_t N = bp::len(B_obj);
  if (N < 1)
    raise(PyExc_ValueError, "lin_rollout_into needs at least one sample");
  const Py_ssize_t nx = bp::len(B_obj[0]), nv = bp::len(B_obj[0][0]);
  const Array A(A_obj, "A", {N, nx, nx}, false), B(B_obj, "B", {N, nx, nv}, false);
  const Array du(du_obj, "du", {N, nv}, false), dx(dx_obj, "dx", {N, nx}, true);
  NoGil no_gil;
  using Map = Eigen::Map<const RowMat>;
  Vec x = Vec::Zero(nx), xn(nx);
  for (Py_ssize_t k = 0; k < N; ++k)
  {
    xn.noalias() = Map(A.data() + k * nx * nx, nx, nx) * x;
    xn.noalias() += Map(B.data() + k * nx * nv, nx, nv) * Eigen::Map<const Vec>(du.data() + k * nv, nv);
    x.swap(xn);
    Eigen::Map<Vec>(dx.data() + k * nx, nx) = x;
  }
}
void box_lq_into(const bp::object &Acl_obj, const bp::object &BP_obj, const bp::object &Kf_obj,
                 const bp::object &Pinv_obj, const bp::object &RS_obj,
                 const bp::object &CQC_obj, const bp::object &su_obj, const bp::object &qx_obj,
                 const bp::object &masks_obj, long rate, long start,
                 const bp::object &work_obj, const bp::object &out_obj)
{
  const Py_ssize_t N = bp::len(BP_obj);
  if (N < 1)
    raise(PyExc_ValueError, "box_lq_into needs at least one sample");
  const Py_ssize_t nx = bp::len(BP_obj[0]), nv = bp::len(BP_obj[0][0]);
  const Py_ssize_t nr = rate ? nv : 0, n = nx + nr, m = nv;
  const Array Acl(Acl_obj, "Acl", {N, nx, nx}, false), BP(BP_obj, "BP", {N, nx, nv}, false);
  const Array Kf(Kf_obj, "Kf", {N, nv, nx}, false), Pinv(Pinv_obj, "Pinv", {nv, nv}, false);
  const Array RSa(RS_obj, "RS", {nv, nv}, false), CQC(CQC_obj, "CQC", {N + 1, nx, nx}, false);
  const Array su(su_obj, "su", {N, nv}, false), qx(qx_obj, "qx", {N, nx}, false);
  const Array masks(masks_obj, "masks", {3, N, nv}, false);
  const Array work(work_obj, "work", {N * (m * n + m + n * n + n)}, true);
  if (start < 0 || start >= N)
    raise(PyExc_ValueError, "box_lq_into: start must be in 0 .. N-1");
  const Array out(out_obj, "out", {4, N, nx > nv ? nx : nv}, true);
  const Py_ssize_t wo = nx > nv ? nx : nv; // the row stride of out
  // the masks' three (N, nv) blocks: free, chain, f
  const double *const fr = masks.data(), *const ch = fr + N * nv, *const f = ch + N * nv;
  double *const dx_out = out.data(), *const a_out = out.data() + N * wo,
               *const du_out = out.data() + 2 * N * wo, *const g_out = out.data() + 3 * N * wo;
  bool ok = true;
  {
    NoGil no_gil;
    using Map = Eigen::Map<const RowMat>;
    using VMap = Eigen::Map<const Vec>;
    const Map Pi(Pinv.data(), nv, nv), RS(RSa.data(), nv, nv);
    const Mat Rt = Pi.transpose() * RS * Pi; // the cost of a in du = Pinv a
    // the recursion's gains and cost-to-go of every stage, kept in `work` between calls:
    // stages after `start` are taken from there (the caller's masks are unchanged there)
    double *const Kr = work.data(), *const kr = Kr + N * m * n, *const Ps = kr + N * m,
                  *const ps = Ps + N * n * n;
    Mat P(n, n), PA(n, n), PB(n, m), Qxx(n, n), Qwx(m, n), Qww(m, m), Ak(n, n), Bk(n, m),
      KRt(nx, nv), T(n, n);
    Vec p(n), pc(n), qw(m), ck(n), hx(n), t(nv);
    Eigen::LLT<Mat> llt(m);
    // terminal: 1/2 dx_N^T CQC_N dx_N + qx_{N-1}^T dx_N
    if (start == N - 1)
    {
      P.setZero();
      p.setZero();
      P.topLeftCorner(nx, nx) = Map(CQC.data() + N * nx * nx, nx, nx);
      p.head(nx) = VMap(qx.data() + (N - 1) * nx, nx);
    }
    else
    {
      P = Map(Ps + (start + 1) * n * n, n, n);
      p = VMap(ps + (start + 1) * n, n);
    }
    Ak.setZero();
    Vec ga(nv), gx(nx);
    for (Py_ssize_t k = start; k >= 0 && ok; --k)
    {
      const Map Acl_k(Acl.data() + k * nx * nx, nx, nx), BP_k(BP.data() + k * nx * nv, nx, nv);
      const Map Kf_k(Kf.data() + k * nv * nx, nv, nx);
      const VMap free_k(fr + k * nv, nv), chain_k(ch + k * nv, nv),
        f_k(f + k * nv, nv), su_k(su.data() + k * nv, nv);
      // top-right of the stage cost in the (x, w) variables: du = -Pinv Kf dx + Pinv a,
      // a = D_free w + D_chain a_prev + f. Cost in (dx, a): 1/2 dx^T Kf^T Rt Kf dx
      // - dx^T Kf^T Rt a + 1/2 a^T Rt a + (Pinv^T su)^T (a - Kf dx).
      KRt.noalias() = Kf_k.transpose() * Rt;           // (nx, nv)
      t.noalias() = Pi.transpose() * su_k;             // d/da of su^T du
      // dynamics: dx' = Acl dx + BP (D_free w + D_chain a_prev + f), a_prev' = a
      Ak.topLeftCorner(nx, nx) = Acl_k;
      for (Py_ssize_t j = 0; j < nr; ++j)
        Ak.block(0, nx, nx, nr).col(j) = BP_k.col(j) * chain_k[j];
      if (nr)
        Ak.bottomRightCorner(nr, nr).diagonal() = chain_k;
      Bk.setZero();
      for (Py_ssize_t j = 0; j < nv; ++j)
        Bk.block(0, j, nx, 1) = BP_k.col(j) * free_k[j];
      if (nr)
        Bk.bottomRows(nr).diagonal() = free_k;
      ck.head(nx).noalias() = BP_k * f_k;
      if (nr)
        ck.tail(nr) = f_k;
      // the Q-function: stage cost plus the cost-to-go of x' = A x + B w + c
      PA.noalias() = P * Ak;
      PB.noalias() = P * Bk;
      pc = p;
      pc.noalias() += P * ck;
      Qxx.noalias() = Ak.transpose() * PA;
      Qwx.noalias() = Bk.transpose() * PA;
      Qww.noalias() = Bk.transpose() * PB;
      hx.noalias() = Ak.transpose() * pc;
      qw.noalias() = Bk.transpose() * pc;
      // stage cost terms. a = S_w w + S_x x + f with S_w = D_free, S_x = [0 D_chain].
      // d2/dx2: Kf^T Rt Kf (dx block), cross terms with a_prev via D_chain, etc.
      Qxx.topLeftCorner(nx, nx).noalias() += KRt * Kf_k;
      if (k)
        Qxx.topLeftCorner(nx, nx) += Map(CQC.data() + k * nx * nx, nx, nx);
      // a-linear part: Rt f + t - Kf... : grad_a = Rt a - KRt^T dx + t
      ga.noalias() = Rt * f_k;                         // at x = 0, w = 0
      ga += t;
      gx.noalias() = -(KRt * f_k);                     // d/d dx at a = f
      gx.noalias() -= Kf_k.transpose() * t;
      hx.head(nx) += gx;
      if (k)
        hx.head(nx) += VMap(qx.data() + (k - 1) * nx, nx);
      for (Py_ssize_t i = 0; i < nv; ++i)
      {
        for (Py_ssize_t j = 0; j < nv; ++j)
        {
          const double r = Rt(i, j);
          Qww(i, j) += free_k[i] * r * free_k[j];
          if (nr)
            Qxx(nx + i, nx + j) += chain_k[i] * r * chain_k[j];
          if (nr)
            Qwx(i, nx + j) += free_k[i] * r * chain_k[j];
        }
        Qww(i, i) += 1.0 - free_k[i];
        qw[i] += free_k[i] * ga[i];
        if (nr)
          hx[nx + i] += chain_k[i] * ga[i];
        for (Py_ssize_t c = 0; c < nx; ++c)
        {
          Qwx(i, c) -= free_k[i] * KRt(c, i);
          if (nr)
            Qxx(nx + i, c) -= chain_k[i] * KRt(c, i), Qxx(c, nx + i) -= chain_k[i] * KRt(c, i);
        }
      }
      llt.compute(Qww);
      if (llt.info() != Eigen::Success)
      {
        ok = false;
        break;
      }
      Eigen::Map<RowMat> K_k(Kr + k * m * n, m, n);
      Eigen::Map<Vec> k_k(kr + k * m, m);
      K_k = -Qwx;
      llt.solveInPlace(K_k);
      k_k = -qw;
      llt.solveInPlace(k_k);
      P = Qxx;
      P.noalias() += Qwx.transpose() * K_k;
      T = P.transpose();
      P = 0.5 * (P + T);
      p = hx;
      p.noalias() += Qwx.transpose() * k_k;
      Eigen::Map<RowMat>(Ps + k * n * n, n, n) = P;
      Eigen::Map<Vec>(ps + k * n, n) = p;
    }
    if (ok)
    {
      Vec x = Vec::Zero(n), w(m), ak(nv), lam(nx), y(nv), dxn(nx);
      for (Py_ssize_t k = 0; k < N; ++k)
      {
        const Map Acl_k(Acl.data() + k * nx * nx, nx, nx), BP_k(BP.data() + k * nx * nv, nx, nv);
        const Map Kf_k(Kf.data() + k * nv * nx, nv, nx);
        const VMap free_k(fr + k * nv, nv), chain_k(ch + k * nv, nv),
          f_k(f + k * nv, nv), su_k(su.data() + k * nv, nv);
        w = Eigen::Map<const Vec>(kr + k * m, m);
        w.noalias() += Eigen::Map<const RowMat>(Kr + k * m * n, m, n) * x;
        ak = f_k + free_k.cwiseProduct(w);
        if (nr)
          ak += chain_k.cwiseProduct(x.tail(nr));
        Eigen::Map<Vec> du_k(du_out + k * wo, nv);
        t = ak;
        t.noalias() -= Kf_k * x.head(nx);
        du_k.noalias() = Pi * t;
        dxn.noalias() = Acl_k * x.head(nx);
        dxn.noalias() += BP_k * ak;
        x.head(nx) = dxn;
        if (nr)
          x.tail(nr) = ak;
        Eigen::Map<Vec>(dx_out + k * wo, nx) = dxn;
        Eigen::Map<Vec>(a_out + k * wo, nv) = ak;
        // lam_{k+1} = d V_{k+1} / d dx_{k+1}
        if (k + 1 < N)
        {
          lam = Eigen::Map<const Vec>(ps + (k + 1) * n, nx);
          lam.noalias() += Eigen::Map<const RowMat>(Ps + (k + 1) * n * n, n, n).topRows(nx) * x;
        }
        else
        {
          lam = VMap(qx.data() + (N - 1) * nx, nx);
          lam.noalias() += Map(CQC.data() + N * nx * nx, nx, nx) * dxn;
        }
        y = su_k;
        y.noalias() += RS * du_k;
        Eigen::Map<Vec> g_k(g_out + k * wo, nv);
        g_k.noalias() = Pi.transpose() * y;
        g_k.noalias() += BP_k.transpose() * lam;
      }
    }
  }
  if (!ok)
    raise(PyExc_ArithmeticError, "box_lq_into: a Qww is not positive definite");
}

// The Newton step of the constrained update's interior-point method (the reference:
// ilc_pin.learning.interior_point.newton_step_python). The LQ problem in the applied
// input's change a_k (the input) and the state s_k = (dx_k, a_{k-1}):
//   dx_{k+1} = Acl_k dx_k + BP_k a_k,  s_0 = 0,
//   stage cost 1/2 dx^T Hxx_k dx + a^T Hwx_k dx + 1/2 a^T Raa a + 1/2 sig_e a^2
//   + 1/2 sig_r (a - a_prev)^2 (each joint) + gx_k dx + ga_k a + gp_k a_prev;
//   terminal 1/2 dx^T Hxx_N dx + gx_N dx.
// The cost-to-go of stage k+1 depends on a_k only through the next state, and a_{k-1}
// enters stage k only through the diagonal rate term, so the recursion takes the
// dx-block products (nx^3) rather than those of the augmented state (nx + nv)^3.
// factor = 1: the backward recursion's gains are computed and kept in `work`; factor = 0:
// only the linear terms are swept, with the gains of the last factor = 1 call.
void ipm_lq_into(const bp::object &Acl_obj, const bp::object &BP_obj, const bp::object &Hxx_obj,
                 const bp::object &Hwx_obj, const bp::object &Raa_obj,
                 const bp::object &sig_obj, const bp::object &gx_obj, const bp::object &ga_obj,
                 const bp::object &gp_obj, long factor, const bp::object &work_obj,
                 const bp::object &dx_obj, const bp::object &a_obj)
{
  const Py_ssize_t N = bp::len(BP_obj);
  if (N < 1)
    raise(PyExc_ValueError, "ipm_lq_into needs at least one sample");
  const Py_ssize_t nx = bp::len(BP_obj[0]), nv = bp::len(BP_obj[0][0]), m = nv;
  const Array Acl(Acl_obj, "Acl", {N, nx, nx}, false), BP(BP_obj, "BP", {N, nx, nv}, false);
  const Array Hxx(Hxx_obj, "Hxx", {N + 1, nx, nx}, false), Hwx(Hwx_obj, "Hwx", {N, nv, nx}, false);
  const Array Raa(Raa_obj, "Raa", {nv, nv}, false);
  const Array sig(sig_obj, "sig", {2, N, nv}, false), gx(gx_obj, "gx", {N + 1, nx}, false);
  const Array ga(ga_obj, "ga", {N, nv}, false), gp(gp_obj, "gp", {N, nv}, false);
  const Array work(work_obj, "work", {N * (2 * m * nx + m * nv + m * m)}, true);
  const Array dx_out(dx_obj, "dx", {N, nx}, true), a_out(a_obj, "a", {N, nv}, true);
  bool ok = true;
  {
    NoGil no_gil;
    using Map = Eigen::Map<const RowMat>;
    using VMap = Eigen::Map<const Vec>;
    const double *const sig_e = sig.data(), *const sig_r = sig.data() + N * nv;
    // per stage: Kx (m, nx), Kp (m, nv), the factor L of Qww (m, m), Qwx (m, nx); the
    // feedforward kff (m) of the current sweep in a buffer of its own
    const Py_ssize_t stride = 2 * m * nx + m * nv + m * m;
    std::vector<double> kff_all(N * m);
    Vec px = VMap(gx.data() + N * nx, nx), pxn(nx), pp = Vec::Zero(nv), qw(m);
    if (factor)
    {
      RowMat Pxx = Map(Hxx.data() + N * nx * nx, nx, nx), Pxp = RowMat::Zero(nx, nv),
             Ppp = RowMat::Zero(nv, nv), T1(m, nx), Qxx(nx, nx), Qwx(m, nx), Qww(m, m),
             PA(nx, nx), Kx(m, nx), Kp(m, nv);
      const Map R(Raa.data(), nv, nv);
      Eigen::LLT<Mat> llt(m);
      for (Py_ssize_t k = N - 1; k >= 0; --k)
      {
        const Map A(Acl.data() + k * nx * nx, nx, nx), B(BP.data() + k * nx * nv, nx, nv);
        const VMap se(sig_e + k * nv, nv), sr(sig_r + k * nv, nv);
        T1.noalias() = B.transpose() * Pxx;
        T1 += Pxp.transpose();
        PA.noalias() = Pxx * A;
        // Qxx and P are symmetric: only their lower triangles are computed
        Qxx = Map(Hxx.data() + k * nx * nx, nx, nx);
        Qxx.triangularView<Eigen::Lower>() += A.transpose() * PA;
        Qwx = Map(Hwx.data() + k * nv * nx, nv, nx);
        Qwx.noalias() += T1 * A;
        Qww = R;
        Qww.noalias() += T1 * B;
        Qww.noalias() += B.transpose() * Pxp;
        Qww += Ppp;
        Qww.diagonal() += se + sr;
        qw = VMap(ga.data() + k * nv, nv);
        qw.noalias() += B.transpose() * px;
        qw += pp;
        llt.compute(Qww);
        if (llt.info() != Eigen::Success)
        {
          ok = false;
          break;
        }
        double *const wk = work.data() + k * stride;
        Kx = -Qwx;
        llt.solveInPlace(Kx);
        Kp = sr.asDiagonal();  // -Qwp = diag(sr)
        llt.solveInPlace(Kp);
        Eigen::Map<Vec> kff(kff_all.data() + k * m, m);
        kff = -qw;
        llt.solveInPlace(kff);
        Eigen::Map<RowMat>(wk, m, nx) = Kx;
        Eigen::Map<RowMat>(wk + m * nx, m, nv) = Kp;
        Eigen::Map<RowMat>(wk + m * nx + m * nv, m, m) = llt.matrixL();
        Eigen::Map<RowMat>(wk + m * nx + m * nv + m * m, m, nx) = Qwx;
        // the cost-to-go of stage k
        pxn = VMap(gx.data() + k * nx, nx);
        pxn.noalias() += A.transpose() * px;
        pxn.noalias() += Qwx.transpose() * kff;
        px = pxn;
        pp = VMap(gp.data() + k * nv, nv) - sr.cwiseProduct(kff);
        Pxx = Qxx;
        Pxx.triangularView<Eigen::Lower>() += Qwx.transpose() * Kx;
        PA = Pxx.selfadjointView<Eigen::Lower>();
        Pxx = PA;
        Pxp.noalias() = Qwx.transpose() * Kp;
        Ppp = -(sr.asDiagonal() * Kp);
        Ppp.diagonal() += sr;
      }
    }
    else
    {
      Vec t(m);
      for (Py_ssize_t k = N - 1; k >= 0; --k)
      {
        const Map A(Acl.data() + k * nx * nx, nx, nx), B(BP.data() + k * nx * nv, nx, nv);
        const VMap sr(sig_r + k * nv, nv);
        const double *const wk = work.data() + k * stride;
        const Map L_k(wk + m * nx + m * nv, m, m), Qwx_k(wk + m * nx + m * nv + m * m, m, nx);
        qw = VMap(ga.data() + k * nv, nv);
        qw.noalias() += B.transpose() * px;
        qw += pp;
        t = -qw;
        L_k.triangularView<Eigen::Lower>().solveInPlace(t);
        L_k.transpose().triangularView<Eigen::Upper>().solveInPlace(t);
        Eigen::Map<Vec>(kff_all.data() + k * m, m) = t;
        pxn = VMap(gx.data() + k * nx, nx);
        pxn.noalias() += A.transpose() * px;
        pxn.noalias() += Qwx_k.transpose() * t;
        px = pxn;
        pp = VMap(gp.data() + k * nv, nv) - sr.cwiseProduct(t);
      }
    }
    if (ok)
    {
      Vec x = Vec::Zero(nx), xn(nx), p = Vec::Zero(nv), w(m);
      for (Py_ssize_t k = 0; k < N; ++k)
      {
        const Map A(Acl.data() + k * nx * nx, nx, nx), B(BP.data() + k * nx * nv, nx, nv);
        const double *const wk = work.data() + k * stride;
        w = VMap(kff_all.data() + k * m, m);
        w.noalias() += Map(wk, m, nx) * x;
        w.noalias() += Map(wk + m * nx, m, nv) * p;
        xn.noalias() = A * x;
        xn.noalias() += B * w;
        x.swap(xn);
        p = w;
        Eigen::Map<Vec>(dx_out.data() + k * nx, nx) = x;
        Eigen::Map<Vec>(a_out.data() + k * nv, nv) = w;
      }
    }
  }
  if (!ok)
    raise(PyExc_ArithmeticError, "ipm_lq_into: a Qww is not positive definite");
}

BOOST_PYTHON_MODULE(_linearize)
{
  bp::def("step_jacobians_into", &step_jacobians_into,
          (bp::arg("model"), "q", "v", "u", "damping", "dt", "substeps", "threads", "A", "B"),
          "RK4 step Jacobians along a trial into preallocated A, B.");
  bp::def("riccati_gains_into", &riccati_gains_into,
          (bp::arg("A"), "B", "C", "Q", "R", "S", "K", "L"),
          "The trial-independent part of the Riccati sweep: K and the factor L of H.");
  bp::def("riccati_apply_into", &riccati_apply_into,
          (bp::arg("A"), "B", "C", "Q", "S", "K", "L", "e", "u", "du"),
          "The affine sweep and forward pass of the Riccati solution into du.");
  bp::def("lq_into", &lq_into,
          (bp::arg("A"), "B", "c", "H", "h", "H_N", "h_N", "x", "w"),
          "The time-varying affine LQ problem's minimiser into x, w.");
  bp::def("box_lq_into", &box_lq_into,
          (bp::arg("Acl"), "BP", "Kf", "Pinv", "RS", "CQC", "su", "qx", "masks", "rate",
           "start", "work", "out"),
          "One active-set step of the constrained update: x, a, du and the gradient in a.");
  bp::def("lin_rollout_into", &lin_rollout_into, (bp::arg("A"), "B", "du", "dx"),
          "The linearization's states dx_1..dx_N driven by du.");
  bp::def("ipm_lq_into", &ipm_lq_into,
          (bp::arg("Acl"), "BP", "Hxx", "Hwx", "Raa", "sig", "gx", "ga", "gp", "factor", "work",
           "dx", "a"),
          "The Newton step of the constrained update's interior-point method into dx, a.");
}
