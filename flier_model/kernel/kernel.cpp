// The compiled evaluation kernel: dynamics.evaluate of a contact set, sticking and slipping
// contacts (friction.py's slip rows), in one call (see flier_model/kernel/__init__.py for the buffer layouts and the fallbacks).
//
// Every formula mirrors the Python reference line by line (dynamics.py, contact.py,
// soft_contact.py): same frames, same sign conventions, the same order of operations where it
// costs nothing, so the two agree to round-off. Python stays the reference; this file is a
// transcription of it, not a second model.
//
// C interface (ctypes, raw double pointers; no Python headers needed):
//   flier_kernel_create(model_file, sizes, sole_ints, sole_dims, sphere_ints, sphere_dbls, law, err)
//   flier_kernel_info(k, out_ints)   nq, nv, njoints, nframes of the loaded model, output size, CONTACT_BLOCK
//   flier_kernel_joint_name(k, i, buf, len)
//   flier_kernel_evaluate(k, in, out) -> 0 ok, 1 non-finite input, 2 H not positive definite,
//                                        5 a slip direction of the wrong length for its contact
//   flier_kernel_destroy(k)
#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/serialization.hpp>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <exception>
#include <string>
#include <vector>

namespace {

using Eigen::Index;
using Eigen::Map;
using Eigen::Matrix3d;
using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::VectorXd;
typedef Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> RowMat;
typedef Eigen::Matrix<double, 3, 3, Eigen::RowMajor> RowMat3;
typedef Eigen::Matrix<double, 6, Eigen::Dynamic> Matrix6x;
const auto LWA = pinocchio::LOCAL_WORLD_ALIGNED;
const double GRAVITY = 9.81;  // spatial.GRAVITY

enum { NONE = 0, FULL = 1, EDGE = 2, CORNER = 3 };

// One sole's contact in the input (__init__.py's NativeKernel._pack_contacts writes it): character,
// number of corner indices, the indices (2), the edge's free axis, compliant flag, anchor_p (3),
// anchor_R (9, row major); then the slip: flag (contact.slip set: constraint_rows' slipping tilt
// rows), stored direction d (3, zero padded), its length (0: no mode has the contact slip, its rows
// stay the no-slip ones), the torsional radius rho, the kinetic coefficient mu_k.
const int CONTACT_BLOCK = 25;
enum { C_SLIP = 18, C_DIR = 19, C_NDIR = 22, C_RHO = 23, C_MU = 24 };
const double BLEND_SPEED = 1e-4;  // friction.BLEND_SPEED

inline Vector3d cross(const Vector3d & a, const Vector3d & b)
{  // spatial.cross, term by term
  return Vector3d(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]);
}

struct Group
{
  int joint;
  int sole;  // -1: always active; else only while that sole is compliant
  int first;  // index of its first sphere in the output
  std::vector<Vector3d> centers;
  std::vector<double> radii;
};

// Output layout (doubles); __init__.py's _layout computes the same offsets.
struct Layout
{
  Index qdot, a, H, soles, sole_size, soft, size;
  // offsets inside one sole's block
  Index R_S, p_center, J_center, drift_center, p_corners, J_corners, drift_corners, gaps, m, J, A, s, s_dot,
    p_point, rot_axes, F, force, torque, normal, cop, margins, mk, E, G;
  Index gen, sforce, storque, depth, hit, C, f;
  void make(Index nq, Index nv, Index nsoles, Index nspheres)
  {
    Index k = 0;
    R_S = k; k += 9; p_center = k; k += 3; J_center = k; k += 6 * nv; drift_center = k; k += 6;
    p_corners = k; k += 12; J_corners = k; k += 12 * nv; drift_corners = k; k += 12; gaps = k; k += 4;
    m = k; k += 1; J = k; k += 6 * nv; A = k; k += 6; s = k; k += 6; s_dot = k; k += 6; p_point = k; k += 3;
    rot_axes = k; k += 9; F = k; k += 6; force = k; k += 3; torque = k; k += 3; normal = k; k += 1;
    cop = k; k += 2; margins = k; k += 4;
    mk = k; k += 1; E = k; k += 18; G = k; k += 3 * nv;  // a slipping contact's kept rows, E, G
    sole_size = k;
    qdot = 0; a = nq; H = nq + nv; soles = H + nv * nv; soft = soles + nsoles * sole_size;
    k = soft; gen = k; k += nv; sforce = k; k += 3; storque = k; k += 3; depth = k; k += 1;
    hit = k; k += nspheres; C = k; k += 3 * nspheres; f = k; k += 3 * nspheres;
    size = k;
  }
};

struct Foot
{
  Matrix3d R_S;
  Vector3d p_center;
  Matrix6x J_center;
  Eigen::Matrix<double, 6, 1> drift_center;
  Vector3d p_corners[4];
  Eigen::Matrix<double, 3, Eigen::Dynamic> J_corners[4];
  Vector3d drift_corners[4];
};

struct Rows
{
  int m = 0, k = 0;  // rows, rotational rows
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic> J;
  VectorXd A, s, s_dot;
  Vector3d p_point;
  Eigen::Matrix<double, Eigen::Dynamic, 3> axes;  // k x 3
  // a slipping contact (friction.slip_rows): its mk kept rows, G = E^T J, E (m x mk); m rows above
  // stay the full (sticking) rows, the ones the output and the reaction's wrench use
  bool slip = false;
  int mk = 0;
  MatrixXd E, G, J_kept;
  VectorXd rhs_kept;
};

// dynamics.RANK_CUT, RANK_KEEP and rank_weight: the share of a singular direction of the reaction
// system in the reaction, by its singular value over the largest (0 below RANK_CUT, 1 above
// RANK_KEEP, a smoothstep in log10 between).
const double RANK_CUT = 1e-10, RANK_KEEP = 1e-8;

double rank_weight(double ratio)
{
  if (!(ratio > RANK_CUT))
    return 0.0;
  if (ratio >= RANK_KEEP)
    return 1.0;
  const double lo = std::log10(RANK_CUT), hi = std::log10(RANK_KEEP);
  const double x = (std::log10(ratio) - lo) / (hi - lo);
  return x * x * (3.0 - 2.0 * x);
}

struct Kernel
{
  pinocchio::Model model;
  pinocchio::Data data;
  int nq = 0, nv = 0, nsoles = 0, nspheres = 0;
  std::vector<int> sole_fid;
  std::vector<std::array<int, 4>> corner_fid;
  std::vector<double> half_l, half_w;
  std::vector<Group> groups;
  double k_law = 0, p_law = 0, alpha_law = 0, mu_law = 0, vs_law = 0;
  Layout L;
  // work space
  std::vector<Foot> feet;
  std::vector<Rows> rows;
  Matrix6x Jtmp;
  Eigen::SelfAdjointEigenSolver<MatrixXd> eig;
  Eigen::LDLT<MatrixXd> ldlt;
  Eigen::JacobiSVD<MatrixXd> svd;
  // what a Rosenbrock step's W is built from (integrators/stiffness.py's ContactPDW): the mass
  // matrix and the stacked contact rows J, G of the one evaluation made with keep_rows set
  bool keep_rows = false;
  MatrixXd kept_H, kept_J, kept_G;
};

void foot_kinematics(Kernel & K, int i, Foot & fk)
{
  auto & model = K.model;
  auto & data = K.data;
  const int fid = K.sole_fid[i];
  fk.J_center.setZero(6, K.nv);
  pinocchio::getFrameJacobian(model, data, fid, LWA, fk.J_center);
  fk.drift_center = pinocchio::getFrameClassicalAcceleration(model, data, fid, LWA).toVector();  // frames.hpp
  for (int c = 0; c < 4; ++c)
  {
    const int cid = K.corner_fid[i][c];
    fk.p_corners[c] = data.oMf[cid].translation();
    K.Jtmp.setZero();
    pinocchio::getFrameJacobian(model, data, cid, LWA, K.Jtmp);
    fk.J_corners[c] = K.Jtmp.topRows<3>();
    fk.drift_corners[c] = pinocchio::getFrameClassicalAcceleration(model, data, cid, LWA).linear();
  }
  fk.R_S = data.oMf[fid].rotation();
  fk.p_center = data.oMf[fid].translation();
}

struct Obj
{
  Vector3d p, v, w, a, alpha;
  Matrix3d R;
};

// contact.constraint_rows (`slipping`: contact.slip set, the modes having it slip).
void constraint_rows(const Foot & fk, int ch, const int * idx, int free_axis, const Vector3d & anchor_p,
                     const Matrix3d & anchor_R, bool slipping, const Obj & obj, const VectorXd & v, int nv, Rows & r)
{
  Vector3d p, ap;
  Eigen::Matrix<double, 3, Eigen::Dynamic> Jv(3, nv);
  if (ch == FULL)
  {
    p = fk.p_center;
    Jv = fk.J_center.topRows<3>();
    ap = fk.drift_center.head<3>();
  }
  else if (ch == CORNER)
  {  // mean of one row: itself
    p = fk.p_corners[idx[0]];
    Jv = fk.J_corners[idx[0]];
    ap = fk.drift_corners[idx[0]];
  }
  else
  {  // np.mean over the edge's two corners: (x_a + x_b) / 2
    p = (fk.p_corners[idx[0]] + fk.p_corners[idx[1]]) / 2.0;
    Jv = (fk.J_corners[idx[0]] + fk.J_corners[idx[1]]) / 2.0;
    ap = (fk.drift_corners[idx[0]] + fk.drift_corners[idx[1]]) / 2.0;
  }
  const Matrix3d & RO = obj.R;
  const Vector3d d = p - obj.p;
  const Vector3d vP = Jv * v;
  const Vector3d u = vP - obj.v - cross(obj.w, d);
  const int k = ch == FULL ? 3 : ch == EDGE ? 2 : 0;
  const int m = 3 + k;
  r.m = m;
  r.k = k;
  r.J.resize(m, nv);
  r.A.resize(m);
  r.s.resize(m);
  r.s_dot.resize(m);
  r.axes.resize(k, 3);
  r.p_point = p;
  r.J.topRows<3>() = RO.transpose() * Jv;
  r.A.head<3>() = RO.transpose() * (ap - obj.a - cross(obj.alpha, d) - 2.0 * cross(obj.w, u) -
                                     cross(obj.w, cross(obj.w, d)));
  r.s.head<3>() = RO.transpose() * d - anchor_p;
  r.s_dot.head<3>() = RO.transpose() * u;
  if (k == 0)
    return;
  const Matrix3d & RS = fk.R_S;
  const auto Jw = fk.J_center.bottomRows<3>();
  const Vector3d wL = Jw * v;
  const Vector3d drift_w = fk.drift_center.tail<3>();
  if (ch == FULL)
  {
    r.J.bottomRows<3>() = RS.transpose() * Jw;
    r.A.tail<3>() = RS.transpose() * (drift_w - obj.alpha + cross(wL, obj.w));
    r.s_dot.tail<3>() = RS.transpose() * (wL - obj.w);
    const Matrix3d R_rel = RO.transpose() * RS;
    if (slipping)  // the sole may turn about its normal; only its tilt from the anchor counts
      r.s.tail<3>() = R_rel.transpose() * cross(anchor_R.col(2), R_rel.col(2));
    else
    {
      const Matrix3d E = anchor_R.transpose() * R_rel;
      r.s.tail<3>() = pinocchio::log3(E);
    }
    r.axes = RS.transpose();  // rows: the sole's axes in world
    return;
  }
  // _edge_rows
  const Vector3d e = RS.col(free_axis);
  const Vector3d n = RO.col(2);
  Vector3d a1 = cross(n, e);
  a1 /= a1.norm();
  r.axes.row(0) = a1.transpose();
  r.axes.row(1) = n.transpose();
  const Vector3d w_rel = wL - obj.w;
  const Vector3d wn = cross(obj.w, n);
  const Vector3d adot0 = cross(wn, e) + cross(n, cross(wL, e));
  const Vector3d & adot1 = wn;
  r.J.bottomRows<2>() = r.axes * Jw;
  const Vector3d dw = drift_w - obj.alpha;
  r.A[3] = a1.dot(dw) + adot0.dot(w_rel);
  r.A[4] = n.dot(dw) + adot1.dot(w_rel);
  r.s_dot[3] = a1.dot(w_rel);
  r.s_dot[4] = n.dot(w_rel);
  const Matrix3d R_rel = RO.transpose() * RS;
  const Vector3d err = RO * cross(anchor_R.col(free_axis), R_rel.col(free_axis));
  r.s[3] = a1.dot(err);
  r.s[4] = n.dot(err);
}

// friction.slip_direction and slip_rows of a slipping contact whose full rows r are made: the blended
// slip direction from w = (s_dot_x, s_dot_y, rho s_dot_torsion) and the stored direction d, then E,
// G = E^T J and the kept rows' right-hand side. False: d's length is not w's.
bool slip_rows(const double * c, int ch, double omega, double zeta, Rows & r)
{
  const double rho = c[C_RHO], mu = c[C_MU];
  const int kt = (ch == FULL || ch == EDGE) ? r.m - 1 : -1;  // torsion_row
  const int nw = (kt < 0 || rho == 0) ? 2 : 3;  // tangential
  if ((int)c[C_NDIR] != nw)
    return false;
  VectorXd w(nw), d(nw);
  w[0] = r.s_dot[0];
  w[1] = r.s_dot[1];
  if (nw == 3)
    w[2] = rho * r.s_dot[kt];
  for (int j = 0; j < nw; ++j)
    d[j] = c[C_DIR + j];
  const double speed = w.norm();
  const VectorXd blended = w + BLEND_SPEED * std::exp(-speed / BLEND_SPEED) * d;
  // reversed past the stop (a stage beyond the "stick" event): keep opposing d
  const VectorXd dir = blended.dot(d) <= 0 ? d : VectorXd(blended / blended.norm());
  // kept rows: all but x, y and the torsion row, i.e. 2 .. m - 2 (FULL, EDGE) or 2 (CORNER)
  const int mk = kt < 0 ? r.m - 2 : r.m - 3;
  r.slip = true;
  r.mk = mk;
  r.E.setZero(r.m, mk);
  for (int col = 0; col < mk; ++col)
    r.E(2 + col, col) = 1.0;
  r.E(0, 0) = -mu * dir[0];  // the normal row's column is the first kept one
  r.E(1, 0) = -mu * dir[1];
  if (kt >= 0 && nw == 3)
    r.E(kt, 0) = -mu * rho * dir[2];
  r.G = r.E.transpose() * r.J;
  r.J_kept = r.J.middleRows(2, mk);
  r.rhs_kept = -(r.A.segment(2, mk) + 2 * zeta * omega * r.s_dot.segment(2, mk) + omega * omega * r.s.segment(2, mk));
  return true;
}

template<typename M>
void put_row_major(double * out, const Eigen::MatrixBase<M> & X)
{
  Map<RowMat>(out, X.rows(), X.cols()) = X;
}

int evaluate(Kernel & K, const double * in, double * out)
{
  const int nq = K.nq, nv = K.nv, n = nv - 6, ns = K.nsoles;
  const Map<const VectorXd> q(in, nq);
  const VectorXd v = Map<const VectorXd>(in + nq, nv);
  const Map<const VectorXd> tau(in + nq + nv, n);
  const double * o = in + nq + nv + n;
  if (!q.allFinite() || !v.allFinite() || !tau.allFinite())
    return 1;
  Obj obj;
  obj.p = Map<const Vector3d>(o);
  obj.R = Map<const RowMat3>(o + 3);
  obj.v = Map<const Vector3d>(o + 12);
  obj.w = Map<const Vector3d>(o + 15);
  obj.a = Map<const Vector3d>(o + 18);
  obj.alpha = Map<const Vector3d>(o + 21);
  const double * cin = o + 24;  // CONTACT_BLOCK per sole
  const double * tail = cin + CONTACT_BLOCK * ns;
  const double omega = tail[0], zeta = tail[1];
  const bool soft_on = tail[2] != 0.0;
  // the support region (SupportRegion: a rectangle cut by a half plane) and, per sole, the
  // corners its rigid contact holds: a rigid sole's corner spheres act at its free corners
  // outside the region (SoftContact.evaluate)
  const bool region_on = tail[3] != 0.0;
  const double x_min = tail[4], x_max = tail[5], y_min = tail[6], y_max = tail[7];
  const bool half_on = tail[8] != 0.0;
  const double hp_nx = tail[9], hp_ny = tail[10], hp_c = tail[11];
  const double * held = tail + 12;  // 4 per sole
  auto contains = [&](const Vector3d & p_O) {
    bool inside = x_min <= p_O[0] && p_O[0] <= x_max && y_min <= p_O[1] && p_O[1] <= y_max;
    if (inside && half_on)
      inside = hp_nx * p_O[0] + hp_ny * p_O[1] <= hp_c;
    return inside;
  };

  auto & model = K.model;
  auto & data = K.data;
  const Layout & L = K.L;
  std::memset(out, 0, sizeof(double) * L.size);

  // mass_matrix_and_velocity_bias
  pinocchio::crba(model, data, q);
  MatrixXd H = data.M.triangularView<Eigen::Upper>();
  H.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
  const VectorXd h_velocity = pinocchio::nonLinearEffects(model, data, q, v);
  // kinematics: nonLinearEffects' forward pass has the joints' placements (liMi), velocities and,
  // gravity being zero in this model, their bias accelerations (a_gf), which are what
  // forwardKinematics(q, v, 0) computes, by the same operations; only the world placements are left
  for (pinocchio::JointIndex i = 1; i < (pinocchio::JointIndex)model.njoints; ++i)
  {
    const pinocchio::JointIndex parent = model.parents[i];
    data.oMi[i] = parent > 0 ? data.oMi[parent] * data.liMi[i] : data.liMi[i];
    data.a[i] = data.a_gf[i];
  }
  pinocchio::computeJointJacobians(model, data);  // from those placements
  pinocchio::updateFramePlacements(model, data);
  for (int i = 0; i < ns; ++i)
    foot_kinematics(K, i, K.feet[i]);

  VectorXd T = VectorXd::Zero(nv);
  T.tail(n) = tau;
  // soft contact (SoftContact.evaluate)
  if (soft_on)
  {
    const Vector3d nrm = obj.R.col(2);
    VectorXd gen = VectorXd::Zero(nv);
    Vector3d force = Vector3d::Zero(), torque = Vector3d::Zero();
    double deepest = 0.0;
    for (const Group & g : K.groups)
    {
      const bool rigid_sole = g.sole >= 0 && cin[CONTACT_BLOCK * g.sole + 5] == 0.0;
      if (rigid_sole && !region_on)
        continue;
      const pinocchio::SE3 & M = data.oMi[g.joint];
      // a sole's corner spheres sit one radius above its corners, along the sole normal
      const Vector3d sole_normal = rigid_sole ? Vector3d(M.rotation() *
          model.frames[K.sole_fid[g.sole]].placement.rotation().col(2)) : Vector3d::Zero();
      bool any = false;
      pinocchio::Motion vj;
      Vector3d fsum = Vector3d::Zero(), msum = Vector3d::Zero(), tsum = Vector3d::Zero();
      for (size_t s = 0; s < g.radii.size(); ++s)
      {
        const Vector3d P = M.translation() + M.rotation() * g.centers[s];
        const double delta = g.radii[s] - (P - obj.p).dot(nrm);
        if (!(delta > 0))
          continue;
        if (rigid_sole && (held[4 * g.sole + s] != 0.0 ||
                           contains(obj.R.transpose() * (P - g.radii[s] * sole_normal - obj.p))))
          continue;
        if (!any)
        {
          vj = pinocchio::getVelocity(model, data, g.joint, LWA);
          any = true;
        }
        const Vector3d C = P - g.radii[s] * nrm;
        const Vector3d r = C - M.translation();
        const Vector3d v_body = vj.linear() + cross(vj.angular(), r);
        const Vector3d v_obj = obj.v + cross(obj.w, C - obj.p);
        const Vector3d u = v_body - v_obj;
        const double un = u.dot(nrm);
        const double fn = K.k_law * std::pow(std::max(delta, 0.0), K.p_law) *
                          std::max(1.0 + K.alpha_law * -un, 0.0);
        const Vector3d ut = u - un * nrm;
        const Vector3d ft = -(K.mu_law * fn / std::sqrt(ut.dot(ut) + K.vs_law * K.vs_law)) * ut;
        const Vector3d f = fn * nrm + ft;
        fsum += f;
        msum += cross(r, f);
        tsum += cross(C - obj.p, f);
        const int idx = g.first + (int)s;
        out[L.hit + idx] = 1.0;
        Map<Vector3d>(out + L.C + 3 * idx) = C;
        Map<Vector3d>(out + L.f + 3 * idx) = f;
        deepest = std::max(deepest, delta);
      }
      if (!any)
        continue;
      K.Jtmp.setZero();
      pinocchio::getJointJacobian(model, data, g.joint, LWA, K.Jtmp);
      gen += K.Jtmp.topRows<3>().transpose() * fsum + K.Jtmp.bottomRows<3>().transpose() * msum;
      force += fsum;
      torque += tsum;
    }
    T += gen;
    Map<VectorXd>(out + L.gen, nv) = gen;
    Map<Vector3d>(out + L.sforce) = force;
    Map<Vector3d>(out + L.storque) = torque;
    out[L.depth] = deepest;
  }

  // rows of the contacts
  int mtot = 0;
  bool any_slip = false;
  for (int i = 0; i < ns; ++i)
  {
    const double * c = cin + CONTACT_BLOCK * i;
    const int ch = (int)c[0];
    Rows & r = K.rows[i];
    r.m = 0;
    r.slip = false;
    if (ch == NONE)
      continue;
    const int idx[2] = {(int)c[2], (int)c[3]};
    const Vector3d anchor_p = Map<const Vector3d>(c + 6);
    const Matrix3d anchor_R = Map<const RowMat3>(c + 9);
    constraint_rows(K.feet[i], ch, idx, (int)c[4], anchor_p, anchor_R, c[C_SLIP] != 0.0, obj, v, nv, r);
    if (c[C_SLIP] != 0.0 && c[C_NDIR] != 0.0)
    {
      if (!slip_rows(c, ch, omega, zeta, r))
        return 5;
      any_slip = true;
    }
    mtot += r.slip ? r.mk : r.m;
  }

  Eigen::LLT<MatrixXd> chol(H);
  if (chol.info() != Eigen::Success)
    return 2;
  if (K.keep_rows)
  {
    K.kept_H = H;
    K.kept_J.resize(0, nv);
    K.kept_G.resize(0, nv);
  }
  // gravity_acceleration: R^T (0, 0, -g) on the basic body's linear rows
  const Eigen::Quaterniond quat(q[6], q[3], q[4], q[5]);
  const Matrix3d Rb = quat.toRotationMatrix();
  VectorXd a = chol.solve(T - h_velocity);
  for (int j = 0; j < 3; ++j)
    a[j] = Rb(2, j) * -GRAVITY + a[j];
  if (mtot > 0)
  {
    MatrixXd J(mtot, nv);
    MatrixXd G;  // = J unless a contact slips
    if (any_slip)
      G.resize(mtot, nv);
    VectorXd rhs(mtot);
    int k = 0;
    for (int i = 0; i < ns; ++i)
    {
      const Rows & r = K.rows[i];
      if (r.m == 0)
        continue;
      if (r.slip)
      {
        J.middleRows(k, r.mk) = r.J_kept;
        G.middleRows(k, r.mk) = r.G;
        rhs.segment(k, r.mk) = r.rhs_kept;
        k += r.mk;
        continue;
      }
      J.middleRows(k, r.m) = r.J;
      if (any_slip)
        G.middleRows(k, r.m) = r.J;
      rhs.segment(k, r.m) = -(r.A + 2 * zeta * omega * r.s_dot + omega * omega * r.s);
      k += r.m;
    }
    if (K.keep_rows)
    {
      K.kept_J = J;
      K.kept_G = any_slip ? G : J;
    }
    const MatrixXd MinvGT = chol.solve(any_slip ? G.transpose() : J.transpose());
    const MatrixXd S = J * MinvGT;
    const VectorXd b = rhs - J * a;
    VectorXd F;
    if (mtot <= 6)
      F = S.partialPivLu().solve(b);
    else if (any_slip)
    {  // dynamics.minimum_norm_solve of the non-symmetric J H^-1 G^T: by its SVD, each singular
      // direction weighted by rank_weight (all weights 1 at full rank: the least squares, lstsq's)
      K.svd.compute(S, Eigen::ComputeFullU | Eigen::ComputeFullV);
      const VectorXd & sv = K.svd.singularValues();
      const VectorXd Ub = K.svd.matrixU().transpose() * b;
      VectorXd y = VectorXd::Zero(mtot);
      for (int j = 0; j < mtot; ++j)
      {
        const double w = rank_weight(sv[j] / sv[0]);
        if (w > 0)
          y[j] = w * Ub[j] / sv[j];
      }
      F = K.svd.matrixV() * y;
    }
    else if (K.ldlt.compute(S).info() == Eigen::Success && K.ldlt.isPositive()
             && K.ldlt.vectorD().minCoeff() > 1e-6 * K.ldlt.vectorD().maxCoeff())
      // well conditioned: the solution to round-off, without the eigensolver's cost. The pivots'
      // spread gate sits far above RANK_KEEP, so that a system reaching into the rank band takes the
      // weighted path (at the Bioloid's redundant stance the pivot ratio is 4.9e-13)
      F = K.ldlt.solve(b);
    else
    {  // dynamics.solve_reactions: the minimum-norm solution with each singular direction weighted
      // by rank_weight. S = J H^-1 J^T is symmetric positive semi-definite, so its singular values
      // are its eigenvalues' magnitudes and its eigenvectors its singular vectors: the same solution
      // from the symmetric eigensolver, several times cheaper than an SVD.
      K.eig.compute(S);
      const VectorXd & lam = K.eig.eigenvalues();
      const MatrixXd & V = K.eig.eigenvectors();
      const double lam_max = lam.cwiseAbs().maxCoeff();
      const VectorXd Vb = V.transpose() * b;
      VectorXd y = VectorXd::Zero(mtot);
      for (int j = 0; j < mtot; ++j)
      {
        const double w = rank_weight(std::abs(lam[j]) / lam_max);
        if (w > 0)
          y[j] = w * Vb[j] / lam[j];
      }
      F = V * y;
    }
    a += MinvGT * F;
    k = 0;
    for (int i = 0; i < ns; ++i)
    {
      const Rows & r = K.rows[i];
      if (r.m == 0)
        continue;
      double * so = out + L.soles + i * L.sole_size;
      // the reaction on the full rows: r.full_reaction (E F for a slipping contact)
      const VectorXd Fi = r.slip ? VectorXd(r.E * F.segment(k, r.mk)) : VectorXd(F.segment(k, r.m));
      k += r.slip ? r.mk : r.m;
      const Foot & fk = K.feet[i];
      // sole_reaction / wrench_from_rows
      const Vector3d force = obj.R * Fi.head<3>();
      Vector3d torque = cross(r.p_point - fk.p_center, force);
      if (r.k > 0)
        torque = r.axes.transpose() * Fi.tail(r.k) + torque;
      const double normal = Fi[2];
      const int ch = (int)cin[CONTACT_BLOCK * i];
      if (ch == FULL)
      {
        const Vector3d xS = fk.R_S.col(0), yS = fk.R_S.col(1), zS = fk.R_S.col(2);
        const double fn = zS.dot(force);
        const double tx = xS.dot(torque), ty = yS.dot(torque);
        const double hl = K.half_l[i], hw = K.half_w[i];
        so[L.margins + 0] = hl * fn + ty;
        so[L.margins + 1] = hw * fn + tx;
        so[L.margins + 2] = hl * fn - ty;
        so[L.margins + 3] = hw * fn - tx;
        so[L.cop + 0] = fn != 0 ? -ty / fn : NAN;
        so[L.cop + 1] = fn != 0 ? tx / fn : NAN;
      }
      else if (ch == EDGE)
      {
        const int ia = (int)cin[CONTACT_BLOCK * i + 2], ib = (int)cin[CONTACT_BLOCK * i + 3];
        Vector3d e = fk.p_corners[ib] - fk.p_corners[ia];
        const double half = e.norm() / 2;
        e /= 2 * half;
        const Vector3d nrm = obj.R.col(2);
        const Vector3d torque_mid = torque + cross(fk.p_center - r.p_point, force);
        const double lever = torque_mid.dot(cross(nrm, e));
        so[L.margins + 0] = half * normal + lever;
        so[L.margins + 1] = half * normal - lever;
        so[L.cop] = normal != 0 ? -lever / normal : NAN;
      }
      so[L.m] = r.m;
      put_row_major(so + L.J, r.J);
      Map<VectorXd>(so + L.A, r.m) = r.A;
      Map<VectorXd>(so + L.s, r.m) = r.s;
      Map<VectorXd>(so + L.s_dot, r.m) = r.s_dot;
      Map<Vector3d>(so + L.p_point) = r.p_point;
      if (r.k > 0)
        put_row_major(so + L.rot_axes, r.axes);
      if (r.slip)
      {
        so[L.mk] = r.mk;
        put_row_major(so + L.E, r.E);
        put_row_major(so + L.G, r.G);
      }
      Map<VectorXd>(so + L.F, r.m) = Fi;
      Map<Vector3d>(so + L.force) = force;
      Map<Vector3d>(so + L.torque) = torque;
      so[L.normal] = normal;
    }
  }
  Map<VectorXd>(out + L.a, nv) = a;
  // simulator.configuration_rate: position rate R v_lin, quaternion rate 0.5 quat * (w, 0), joint rates
  {
    const Vector3d vlin = v.head<3>(), omega = v.segment<3>(3);
    const Vector3d u(q[3], q[4], q[5]);
    const double w = q[6];
    Map<Vector3d>(out + L.qdot) = Rb * vlin;
    const Vector3d dq = 0.5 * (w * omega + cross(u, omega));
    Map<Vector3d>(out + L.qdot + 3) = dq;
    out[L.qdot + 6] = -0.5 * u.dot(omega);
    Map<VectorXd>(out + L.qdot + 7, n) = v.tail(n);
  }
  Map<MatrixXd>(out + L.H, nv, nv) = H;
  for (int i = 0; i < ns; ++i)
  {
    double * so = out + L.soles + i * L.sole_size;
    const Foot & fk = K.feet[i];
    put_row_major(so + L.R_S, fk.R_S);
    Map<Vector3d>(so + L.p_center) = fk.p_center;
    put_row_major(so + L.J_center, fk.J_center);
    Map<Eigen::Matrix<double, 6, 1>>(so + L.drift_center) = fk.drift_center;
    for (int c = 0; c < 4; ++c)
    {
      Map<Vector3d>(so + L.p_corners + 3 * c) = fk.p_corners[c];
      put_row_major(so + L.J_corners + 3 * nv * c, fk.J_corners[c]);
      Map<Vector3d>(so + L.drift_corners + 3 * c) = fk.drift_corners[c];
      // corner_gaps: (p_corner - p_O) . n
      so[L.gaps + c] = (fk.p_corners[c] - obj.p).dot(obj.R.col(2));
    }
  }
  return 0;
}


// ---- the integrator's inner loop (stepper.py): scipy's DOP853 step, transcribed ----------------
// One accepted step of scipy.integrate.DOP853 (_step_impl with rk_step, the error norm of
// DOP853._estimate_error_norm, the same step-size control) and the three extra stages of its dense
// output, with the right-hand side evaluated here: the object's motion from a second-order hold
// (objects.SecondOrderHold._at), the PD torque (dynamics.pd_torque), the configuration with its
// quaternion normalised (Simulator._split), then evaluate(). The contact set, Baumgarte terms and
// soft contact are fixed in the input template, as they are over one integration segment.
struct Stepper
{
  Kernel * K = nullptr;
  std::vector<double> in, out, fsal, fsal_obj;  // the step's last evaluation and its object kinematics
  int n_joints = 0, o_tau = 0, o_obj = 0, N = 0;
  // hold: still flag, t0, p0, R0 (row major), v0, a0, w0, alpha0, j0, zeta0 (objects.SecondOrderHold)
  bool still = true;
  double t0 = 0;
  Vector3d p0, v0, a0, w0, alpha0, j0, zeta0;
  Matrix3d R0;
  VectorXd q_ref, dq_ref, tau_ff, kp, kd;
  double ref_t0 = 0.0;        // a first-order hold's origin: q_ref + dq_ref (t - ref_t0) when ref_moving
  bool ref_moving = false;
  // DOP853 coefficients (scipy.integrate._ivp.rk.DOP853): A 12x12, B 12, C 12, E3 13, E5 13,
  // A_EXTRA 3x16, C_EXTRA 3
  double A[12][12], B[12], C[12], E3[13], E5[13], AX[3][16], CX[3];
  // ROS34PW2's W at the state it was built (w_t, w_y): the projected inverse inertia's joint
  // columns P_j (nv x n) and the configuration rate G(q) (nq x nv); its factorisation for one c
  bool w_valid = false;
  double w_t = 0.0;
  std::vector<double> w_y;
  MatrixXd w_Pj, w_G, w_PK;
  double w_c = 0.0;
  Eigen::PartialPivLU<MatrixXd> w_lu;
};

inline Matrix3d skew(const Vector3d & x)
{
  Matrix3d S;
  S << 0.0, -x[2], x[1], x[2], 0.0, -x[0], -x[1], x[0], 0.0;
  return S;
}

void left_jacobian_terms(double theta, double & a, double & b, double & da, double & db)
{
  if (theta < 1e-4)
  {
    const double t2 = theta * theta;
    a = 0.5 - t2 / 24;
    b = 1.0 / 6 - t2 / 120;
    da = -theta / 12;
    db = -theta / 60;
    return;
  }
  const double s = std::sin(theta), c = std::cos(theta);
  a = (1 - c) / (theta * theta);
  b = (theta - s) / (theta * theta * theta);
  da = (theta * s - 2 * (1 - c)) / (theta * theta * theta);
  db = (theta * (1 - c) - 3 * (theta - s)) / (theta * theta * theta * theta);
}

// the object's kinematics at t into o (24: p, R row major, v, w, a, alpha)
void hold_at(const Stepper & S, double t, double * o)
{
  if (S.still)
  {
    Map<Vector3d>(o + 0) = S.p0;
    Map<RowMat3>(o + 3) = S.R0;
    std::fill(o + 12, o + 24, 0.0);
    return;
  }
  const double s = t - S.t0;
  const Vector3d phi = S.w0 * s + 0.5 * S.alpha0 * s * s + S.zeta0 * (s * s * s / 6);
  const Vector3d dphi = S.w0 + S.alpha0 * s + S.zeta0 * (0.5 * s * s);
  const Vector3d ddphi = S.alpha0 + S.zeta0 * s;
  const double theta = phi.norm();
  double a, b, da, db;
  left_jacobian_terms(theta, a, b, da, db);
  const Matrix3d P = skew(phi), dP = skew(dphi);
  const Matrix3d J = Matrix3d::Identity() + a * P + b * P * P;
  const double dtheta = theta > 0 ? phi.dot(dphi) / theta : 0.0;
  const Matrix3d dJ = da * dtheta * P + a * dP + db * dtheta * P * P + b * (dP * P + P * dP);
  Matrix3d E;
  if (theta < 1e-8)
    E = Matrix3d::Identity() + P + 0.5 * P * P;
  else
    E = Matrix3d::Identity() + std::sin(theta) / theta * P + (1 - std::cos(theta)) / (theta * theta) * P * P;
  Map<Vector3d>(o + 0) = S.p0 + S.v0 * s + 0.5 * S.a0 * s * s + S.j0 * (s * s * s / 6);
  Map<RowMat3>(o + 3) = E * S.R0;
  Map<Vector3d>(o + 12) = S.v0 + S.a0 * s + S.j0 * (0.5 * s * s);
  Map<Vector3d>(o + 15) = J * dphi;
  Map<Vector3d>(o + 18) = S.a0 + S.j0 * s;
  Map<Vector3d>(o + 21) = dJ * dphi + J * ddphi;
}

int rhs(Stepper & S, double t, const double * y, double * dy)
{
  Kernel & K = *S.K;
  const int nq = K.nq, nv = K.nv;
  double * in = S.in.data();
  std::memcpy(in, y, sizeof(double) * (nq + nv));
  const double qn = std::sqrt(in[3] * in[3] + in[4] * in[4] + in[5] * in[5] + in[6] * in[6]);
  for (int i = 3; i < 7; ++i)
    in[i] /= qn;
  const double dt_ref = S.ref_moving ? t - S.ref_t0 : 0.0;
  for (int j = 0; j < S.n_joints; ++j)
    in[S.o_tau + j] = -S.kp[j] * (in[7 + j] - (S.q_ref[j] + S.dq_ref[j] * dt_ref))
                      - S.kd[j] * (in[nq + 6 + j] - S.dq_ref[j]) + S.tau_ff[j];
  hold_at(S, t, in + S.o_obj);
  const int status = evaluate(K, in, S.out.data());
  if (status != 0)
    return status;
  std::memcpy(dy, S.out.data(), sizeof(double) * (nq + nv));
  for (int i = 0; i < nq + nv; ++i)
    if (!std::isfinite(dy[i]))
      return 4;
  return 0;
}

// out = y + h (sum over the first `rows` stages of weights[r] K[r]), as scipy's rk_step forms a
// stage's state and the step's end (np.dot(K[:s].T, a[:s]) * h)
void y_plus_stages(const double * Kx, int N, const double * weights, int rows, const double * y, double h,
                   double * out)
{
  for (int i = 0; i < N; ++i)
  {
    double acc = 0.0;
    for (int r = 0; r < rows; ++r)
      acc += Kx[r * N + i] * weights[r];
    out[i] = y[i] + acc * h;
  }
}

// io in: t, t_bound, h_abs, max_step, rtol, atol; out: io[6] t_new, io[7] h_abs, io[8] h, io[9] nfev.
// Returns 0 (accepted), 1 (step too small), or the failing evaluation's status (the caller then
// takes scipy's own step, whose Python evaluation says what is wrong).
int dop853_step(Stepper & S, double * io, const double * y, const double * f, double * Kx, double * y_new,
                double * f_new)
{
  const int N = S.N;
  const double t = io[0], t_bound = io[1], max_step = io[3], rtol = io[4], atol = io[5];
  const double min_step = 10 * std::abs(std::nextafter(t, INFINITY) - t);
  double h_abs = io[2] > max_step ? max_step : (io[2] < min_step ? min_step : io[2]);
  bool rejected = false;
  int nfev = 0;
  std::vector<double> ys(N);
  const double exponent = -1.0 / 8;
  while (true)
  {
    if (h_abs < min_step)
    {
      io[9] = nfev;
      return 1;
    }
    double t_new = t + h_abs;
    if (t_new - t_bound > 0)
      t_new = t_bound;
    const double h = t_new - t;
    h_abs = std::abs(h);
    // rk_step
    std::memcpy(Kx, f, sizeof(double) * N);
    for (int s = 1; s < 12; ++s)
    {
      y_plus_stages(Kx, N, S.A[s], s, y, h, ys.data());
      const int st = rhs(S, t + S.C[s] * h, ys.data(), Kx + s * N);
      ++nfev;
      if (st != 0)
      {
        io[9] = nfev;
        return 16 + st;
      }
    }
    y_plus_stages(Kx, N, S.B, 12, y, h, y_new);
    const int st = rhs(S, t + h, y_new, f_new);
    ++nfev;
    if (st != 0)
    {
      io[9] = nfev;
      return 16 + st;
    }
    std::memcpy(S.fsal.data(), S.out.data(), sizeof(double) * S.out.size());
    std::memcpy(S.fsal_obj.data(), S.in.data() + S.o_obj, sizeof(double) * 24);
    std::memcpy(Kx + 12 * N, f_new, sizeof(double) * N);
    // DOP853._estimate_error_norm with scale = atol + max(|y|, |y_new|) rtol
    double e5 = 0.0, e3 = 0.0;
    for (int i = 0; i < N; ++i)
    {
      const double scale = atol + std::max(std::abs(y[i]), std::abs(y_new[i])) * rtol;
      double x5 = 0.0, x3 = 0.0;
      for (int r = 0; r < 13; ++r)
      {
        x5 += Kx[r * N + i] * S.E5[r];
        x3 += Kx[r * N + i] * S.E3[r];
      }
      x5 /= scale;
      x3 /= scale;
      e5 += x5 * x5;
      e3 += x3 * x3;
    }
    double error_norm = 0.0;
    if (!(e5 == 0 && e3 == 0))
      error_norm = std::abs(h) * e5 / std::sqrt((e5 + 0.01 * e3) * N);
    if (error_norm < 1)
    {
      double factor = error_norm == 0 ? 10.0 : std::min(10.0, 0.9 * std::pow(error_norm, exponent));
      if (rejected)
        factor = std::min(1.0, factor);
      h_abs *= factor;
      io[6] = t_new;
      io[7] = h_abs;
      io[8] = h;
      break;
    }
    const double x = 0.9 * std::pow(error_norm, exponent);
    h_abs *= (x > 0.2) ? x : 0.2;  // Python's max(MIN_FACTOR, nan) is MIN_FACTOR
    rejected = true;
  }
  io[9] = nfev;
  return 0;
}

// the dense output's extra stages (DOP853._dense_output_impl) of the step from t_old, y_old of
// length h whose 13 stages are in Kx: only a step whose dense output is asked for (an event in
// it, a sample) pays their three evaluations, as scipy's own DOP853. Returns 0 or 32 + the
// failing evaluation's status.
int dop853_extras(Stepper & S, double t_old, double h, const double * y_old, double * Kx, int * nfev)
{
  const int N = S.N;
  std::vector<double> ys(N);
  for (int e = 0; e < 3; ++e)
  {
    const int s = 13 + e;
    y_plus_stages(Kx, N, S.AX[e], s, y_old, h, ys.data());
    const int st = rhs(S, t_old + S.CX[e] * h, ys.data(), Kx + s * N);
    ++*nfev;
    if (st != 0)
      return 32 + st;
  }
  return 0;
}


// ROS34PW2 (integrators/rosenbrock.py, RosenbrockW._step_impl) with the W of
// integrators/stiffness.py's ContactPDW for the joints' PD law alone, transcribed. While a soft
// sphere touches, W needs the spheres' gains (sphere_gains): the step is then the Python one.

// W at the evaluation just made with K.keep_rows at the state y: P = M^-1 - X (J X)^-1 J M^-1,
// X = M^-1 G^T (projected_inverse_inertia), and G(q) (configuration_rate_matrix). False while a
// sphere touches.
bool build_w(Stepper & S, double t, const double * y)
{
  Kernel & K = *S.K;
  const int nv = K.nv, nq = K.nq, n = nv - 6;
  S.w_valid = false;
  for (int i = 0; i < K.nspheres; ++i)
    if (S.out[K.L.hit + i] != 0.0)
      return false;
  const MatrixXd M_inv = K.kept_H.partialPivLu().inverse();  // np.linalg.inv
  MatrixXd P = M_inv;
  if (K.kept_J.rows() > 0)
  {
    const MatrixXd X = M_inv * K.kept_G.transpose();
    const MatrixXd JX = K.kept_J * X, JM = K.kept_J * M_inv;
    MatrixXd Y = JX.partialPivLu().solve(JM);
    if (!Y.allFinite())  // redundant rows: the least-squares projection
      Y = JX.completeOrthogonalDecomposition().solve(JM);
    P -= X * Y;
  }
  S.w_Pj = P.rightCols(n);
  const double * q = S.in.data();  // the evaluation's q, its quaternion normalised by rhs
  const double x = q[3], yq = q[4], z = q[5], w = q[6];
  S.w_G.setZero(nq, nv);
  S.w_G.topLeftCorner<3, 3>() << 1 - 2 * (yq * yq + z * z), 2 * (x * yq - z * w), 2 * (x * z + yq * w),
    2 * (x * yq + z * w), 1 - 2 * (x * x + z * z), 2 * (yq * z - x * w),
    2 * (x * z - yq * w), 2 * (yq * z + x * w), 1 - 2 * (x * x + yq * yq);
  S.w_G.block<4, 3>(3, 3) << 0.5 * w, -0.5 * z, 0.5 * yq, 0.5 * z, 0.5 * w, -0.5 * x, -0.5 * yq, 0.5 * x, 0.5 * w,
    -0.5 * x, -0.5 * yq, -0.5 * z;
  for (int j = 0; j < n; ++j)
    S.w_G(7 + j, 6 + j) = 1.0;
  S.w_t = t;
  S.w_y.assign(y, y + S.N);
  S.w_c = 0.0;
  S.w_valid = true;
  return true;
}

// c I - W factorised (ContactPDW.solver): E = c I + P_j diag(b + k / c) on the joint columns
bool factor_w(Stepper & S, double c)
{
  const int nv = S.K->nv, n = nv - 6;
  MatrixXd E = MatrixXd::Zero(nv, nv);
  const VectorXd d = S.kd + S.kp / c;
  E.rightCols(n) = S.w_Pj * d.asDiagonal();
  E.diagonal().array() += c;
  S.w_lu.compute(E);
  if (!(std::abs(S.w_lu.determinant()) > 0))
    return false;
  S.w_PK = S.w_Pj * (S.kp / c).asDiagonal();
  S.w_c = c;
  return true;
}

// u = (c I - W)^-1 r: z = E^-1 (r2 - P K / c r1_joints), x = (r1 + G z) / c
void solve_w(const Stepper & S, const double * r, double * u)
{
  const int nv = S.K->nv, nq = S.K->nq, n = nv - 6;
  const Map<const VectorXd> r1(r, nq), r2(r + nq, nv);
  const VectorXd z = S.w_lu.solve(r2 - S.w_PK * r1.segment(7, n));
  Map<VectorXd>(u, nq) = (r1 + S.w_G * z) / S.w_c;
  Map<VectorXd>(u + nq, nv) = z;
}

// rhs at (t, y) keeping its rows for a W
int rhs_keeping_rows(Stepper & S, double t, const double * y, double * dy)
{
  S.K->keep_rows = true;
  const int st = rhs(S, t, y, dy);
  S.K->keep_rows = false;
  return st;
}

// io as dop853_step's; rc = gamma, A (4 x 4), C (4 x 4), m (4), e (4), c (4) of the transformed
// tableau (rosenbrock._Tableau). Returns 0 (accepted), 1 (step too small), 8 (a sphere touches:
// W is the Python one's), 9 (c I - W singular), or 16 + a failing evaluation's status; on any
// code but 0 and 1 the caller takes the Python step.
int ros34pw2_step(Stepper & S, double * io, const double * y, const double * f, const double * rc, double * y_new,
                  double * f_new)
{
  const int N = S.N;
  const double t = io[0], t_bound = io[1], max_step = io[3], rtol = io[4], atol = io[5];
  const double gamma = rc[0];
  const double * A = rc + 1, * C = rc + 17, * m = rc + 33, * e = rc + 37, * c = rc + 41;
  int nfev = 0;
  const bool same = S.w_valid && S.w_t == t && std::memcmp(S.w_y.data(), y, sizeof(double) * N) == 0;
  if (!same)
  {  // W where the integration starts (the Python one's comes from the cached evaluation)
    std::vector<double> dy(N);
    const int st = rhs_keeping_rows(S, t, y, dy.data());
    ++nfev;
    io[9] = nfev;
    if (st != 0)
      return 16 + st;
    if (!build_w(S, t, y))
      return 8;
  }
  const double min_step = 10 * std::abs(std::nextafter(t, INFINITY) - t);
  double h_abs = io[2] > max_step ? max_step : (io[2] < min_step ? min_step : io[2]);
  std::vector<double> U(4 * N), ys(N), fi(N), r(N), err(N);
  bool rejected = false;
  const double exponent = -1.0 / 3;  // -1 / (order_embedded + 1)
  double factor = 1.0;
  while (true)
  {
    if (h_abs < min_step)
    {
      io[9] = nfev;
      return 1;
    }
    double t_new = t + h_abs;
    if (t_new - t_bound > 0)
      t_new = t_bound;
    const double h = t_new - t;
    h_abs = std::abs(h);
    if (!factor_w(S, 1.0 / (h * gamma)))
    {
      io[9] = nfev;
      return 9;
    }
    for (int i = 0; i < 4; ++i)
    {
      if (i == 0)
      {
        solve_w(S, f, U.data());
        continue;
      }
      for (int k = 0; k < N; ++k)
      {
        double acc = 0.0;
        for (int j = 0; j < i; ++j)
          acc += A[4 * i + j] * U[j * N + k];
        ys[k] = y[k] + acc;
      }
      const int st = rhs(S, t + c[i] * h, ys.data(), fi.data());
      ++nfev;
      if (st != 0)
      {
        io[9] = nfev;
        return 16 + st;
      }
      for (int k = 0; k < N; ++k)
      {
        double acc = 0.0;
        for (int j = 0; j < i; ++j)
          acc += C[4 * i + j] * U[j * N + k];
        r[k] = fi[k] + acc / h;
      }
      solve_w(S, r.data(), U.data() + i * N);
    }
    for (int k = 0; k < N; ++k)
    {
      double acc = 0.0, acc_e = 0.0;
      for (int j = 0; j < 4; ++j)
      {
        acc += m[j] * U[j * N + k];
        acc_e += e[j] * U[j * N + k];
      }
      y_new[k] = y[k] + acc;
      r[k] = acc_e / (h * gamma);
    }
    // the error estimate filtered by (I - h gamma W)^-1, as the Python step
    solve_w(S, r.data(), err.data());
    double sum = 0.0;
    for (int k = 0; k < N; ++k)
    {
      const double scale = atol + std::max(std::abs(y[k]), std::abs(y_new[k])) * rtol;
      const double x = err[k] / scale;
      sum += x * x;
    }
    const double error_norm = std::sqrt(sum / N);
    if (error_norm < 1)
    {
      const int st = rhs_keeping_rows(S, t_new, y_new, f_new);
      ++nfev;
      if (st != 0)
      {  // a non-finite end: the Python step rejects it and retries
        io[9] = nfev;
        return 16 + st;
      }
      factor = error_norm == 0 ? 5.0 : std::min(5.0, 0.9 * std::pow(error_norm, exponent));
      if (rejected)
        factor = std::min(1.0, factor);
      io[6] = t_new;
      io[8] = h;
      break;
    }
    factor = !std::isfinite(error_norm) ? 0.2 : std::max(0.2, 0.9 * std::pow(error_norm, exponent));
    h_abs *= factor;
    rejected = true;
  }
  io[7] = h_abs * factor;
  io[9] = nfev;
  std::memcpy(S.fsal.data(), S.out.data(), sizeof(double) * S.out.size());
  std::memcpy(S.fsal_obj.data(), S.in.data() + S.o_obj, sizeof(double) * 24);
  build_w(S, io[6], y_new);  // false while a sphere touches: the next step is the Python one's
  return 0;
}

// an accepted step's end: its evaluation and the object kinematics it was made with, into fsal
// (L.size, then 24: p, R row major, v, w, a, alpha)
void copy_step_end(const Stepper & S, double * fsal)
{
  std::memcpy(fsal, S.fsal.data(), sizeof(double) * S.fsal.size());
  std::memcpy(fsal + S.fsal.size(), S.fsal_obj.data(), sizeof(double) * 24);
}

}  // namespace

extern "C" {

__attribute__((visibility("default"))) void * flier_kernel_create(
  const char * model_file, const int * sizes, const int * sole_ints, const double * sole_dims,
  const int * sphere_ints, const double * sphere_dbls, const double * law, char * err, int errlen)
{
  try
  {
    Kernel * K = new Kernel();
    K->model.loadFromBinary(std::string(model_file));
    K->model.gravity.setZero();  // gravity is added after the solve (dynamics.gravity_acceleration)
    K->data = pinocchio::Data(K->model);
    K->nq = K->model.nq;
    K->nv = K->model.nv;
    K->nsoles = sizes[0];
    K->nspheres = sizes[1];
    const int ngroups = sizes[2];
    for (int i = 0; i < K->nsoles; ++i)
    {
      K->sole_fid.push_back(sole_ints[5 * i]);
      K->corner_fid.push_back({sole_ints[5 * i + 1], sole_ints[5 * i + 2], sole_ints[5 * i + 3], sole_ints[5 * i + 4]});
      K->half_l.push_back(sole_dims[2 * i] / 2);
      K->half_w.push_back(sole_dims[2 * i + 1] / 2);
      for (int j = 0; j < 5; ++j)
        if (sole_ints[5 * i + j] < 0 || sole_ints[5 * i + j] >= (int)K->model.nframes)
          throw std::runtime_error("sole frame index out of range of the loaded model");
    }
    // spheres: per group (joint, sole, count), then per sphere (cx, cy, cz, r)
    int s = 0;
    for (int g = 0; g < ngroups; ++g)
    {
      Group grp;
      grp.joint = sphere_ints[3 * g];
      grp.sole = sphere_ints[3 * g + 1];
      grp.first = s;
      if (grp.joint <= 0 || grp.joint >= (int)K->model.njoints)
        throw std::runtime_error("sphere joint index out of range of the loaded model");
      for (int j = 0; j < sphere_ints[3 * g + 2]; ++j, ++s)
      {
        grp.centers.push_back(Vector3d(sphere_dbls[4 * s], sphere_dbls[4 * s + 1], sphere_dbls[4 * s + 2]));
        grp.radii.push_back(sphere_dbls[4 * s + 3]);
      }
      K->groups.push_back(grp);
    }
    if (s != K->nspheres)
      throw std::runtime_error("sphere count mismatch");
    K->k_law = law[0];
    K->p_law = law[1];
    K->alpha_law = law[2];
    K->mu_law = law[3];
    K->vs_law = law[4];
    K->L.make(K->nq, K->nv, K->nsoles, K->nspheres);
    K->feet.resize(K->nsoles);
    K->rows.resize(K->nsoles);
    K->Jtmp.setZero(6, K->nv);
    return K;
  }
  catch (const std::exception & e)
  {
    std::strncpy(err, e.what(), errlen - 1);
    err[errlen - 1] = 0;
    return nullptr;
  }
}

__attribute__((visibility("default"))) void flier_kernel_info(void * k, int * out)
{
  Kernel * K = static_cast<Kernel *>(k);
  out[0] = K->model.nq;
  out[1] = K->model.nv;
  out[2] = (int)K->model.njoints;
  out[3] = (int)K->model.nframes;
  out[4] = (int)K->L.size;
  out[5] = CONTACT_BLOCK;
}

__attribute__((visibility("default"))) int flier_kernel_joint_name(void * k, int i, char * buf, int len)
{
  Kernel * K = static_cast<Kernel *>(k);
  if (i < 0 || i >= (int)K->model.njoints)
    return -1;
  std::strncpy(buf, K->model.names[i].c_str(), len - 1);
  buf[len - 1] = 0;
  return 0;
}

__attribute__((visibility("default"))) int flier_kernel_evaluate(void * k, const double * in, double * out)
{
  try
  {
    return evaluate(*static_cast<Kernel *>(k), in, out);
  }
  catch (const std::exception &)
  {
    return 3;
  }
}

// For the benchmark's floor (benchmarks/bench.py, B1): microseconds per call, timed in C++ so
// that no binding overhead is counted, of (0) the mass matrix and the velocity bias alone (crba +
// nonLinearEffects: what any method of integrating these equations must compute at every
// evaluation) and (1) the whole evaluation, at the state of `in`. Returns the evaluation's status.
__attribute__((visibility("default"))) int flier_kernel_time(void * k, const double * in, int reps, double * us)
{
  Kernel & K = *static_cast<Kernel *>(k);
  using clock = std::chrono::steady_clock;
  const Eigen::Map<const VectorXd> q(in, K.nq), v(in + K.nq, K.nv);
  std::vector<double> out(K.L.size);
  auto t0 = clock::now();
  for (int i = 0; i < reps; ++i)
  {
    pinocchio::crba(K.model, K.data, q);
    pinocchio::nonLinearEffects(K.model, K.data, q, v);
  }
  auto t1 = clock::now();
  int status = 0;
  for (int i = 0; i < reps; ++i)
    status = evaluate(K, in, out.data());
  auto t2 = clock::now();
  us[0] = std::chrono::duration<double, std::micro>(t1 - t0).count() / reps;
  us[1] = std::chrono::duration<double, std::micro>(t2 - t1).count() / reps;
  return status;
}


// The stepper of one integration segment: template = an evaluate() input with the contact set,
// Baumgarte terms and soft contact packed (q, v, tau, object overwritten per stage); hold = still,
// t0, p0 (3), R0 (9, row major), v0, a0, w0, alpha0, j0, zeta0; pd = q_ref, dq_ref, tau_ff, k, b (n each), then
// the references' hold: its origin t_ref and 1 if q_ref moves along dq_ref from it (first-order), else 0;
// coeffs = A (144), B (12), C (12), E3 (13), E5 (13), A_EXTRA (48), C_EXTRA (3).
__attribute__((visibility("default"))) void * flier_stepper_create(void * k, const double * templ, int templ_size,
                                                                 const double * hold, const double * pd,
                                                                 const double * coeffs)
{
  Kernel * K = static_cast<Kernel *>(k);
  Stepper * S = new Stepper();
  S->K = K;
  S->in.assign(templ, templ + templ_size);
  S->out.assign(K->L.size, 0.0);
  S->fsal.assign(K->L.size, 0.0);
  S->fsal_obj.assign(24, 0.0);
  S->n_joints = K->nv - 6;
  S->o_tau = K->nq + K->nv;
  S->o_obj = S->o_tau + S->n_joints;
  S->N = K->nq + K->nv;
  S->still = hold[0] != 0.0;
  S->t0 = hold[1];
  S->p0 = Map<const Vector3d>(hold + 2);
  S->R0 = Map<const RowMat3>(hold + 5);
  S->v0 = Map<const Vector3d>(hold + 14);
  S->a0 = Map<const Vector3d>(hold + 17);
  S->w0 = Map<const Vector3d>(hold + 20);
  S->alpha0 = Map<const Vector3d>(hold + 23);
  S->j0 = Map<const Vector3d>(hold + 26);
  S->zeta0 = Map<const Vector3d>(hold + 29);
  const int n = S->n_joints;
  S->q_ref = Map<const VectorXd>(pd, n);
  S->dq_ref = Map<const VectorXd>(pd + n, n);
  S->tau_ff = Map<const VectorXd>(pd + 2 * n, n);
  S->kp = Map<const VectorXd>(pd + 3 * n, n);
  S->kd = Map<const VectorXd>(pd + 4 * n, n);
  S->ref_t0 = pd[5 * n];
  S->ref_moving = pd[5 * n + 1] != 0.0;
  const double * c = coeffs;
  for (int i = 0; i < 12; ++i)
    for (int j = 0; j < 12; ++j)
      S->A[i][j] = *c++;
  for (int i = 0; i < 12; ++i) S->B[i] = *c++;
  for (int i = 0; i < 12; ++i) S->C[i] = *c++;
  for (int i = 0; i < 13; ++i) S->E3[i] = *c++;
  for (int i = 0; i < 13; ++i) S->E5[i] = *c++;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 16; ++j)
      S->AX[i][j] = *c++;
  for (int i = 0; i < 3; ++i) S->CX[i] = *c++;
  return S;
}

// fsal: the evaluation at the step's end (L.size), then its object kinematics (24: p, R row
// major, v, w, a, alpha)
__attribute__((visibility("default"))) int flier_stepper_step(void * s, double * io, const double * y,
                                                            const double * f, double * K_ext, double * y_new,
                                                            double * f_new, double * fsal)
{
  try
  {
    Stepper & S = *static_cast<Stepper *>(s);
    const int code = dop853_step(S, io, y, f, K_ext, y_new, f_new);
    if (code == 0)
      copy_step_end(S, fsal);
    return code;
  }
  catch (const std::exception &)
  {
    return 3;
  }
}

// DOP853's extra stages of the last step (dop853_extras): io[0] t_old, io[1] h; out io[9] nfev
__attribute__((visibility("default"))) int flier_stepper_extras(void * s, double * io, const double * y_old,
                                                              double * K_ext)
{
  try
  {
    int nfev = 0;
    const int code = dop853_extras(*static_cast<Stepper *>(s), io[0], io[1], y_old, K_ext, &nfev);
    io[9] = nfev;
    return code;
  }
  catch (const std::exception &)
  {
    return 3;
  }
}

// One ROS34PW2 step (ros34pw2_step): io, y, f, y_new, f_new, fsal as flier_stepper_step; rc the
// transformed tableau
__attribute__((visibility("default"))) int flier_stepper_rosenbrock_step(void * s, double * io, const double * y,
                                                                       const double * f, const double * rc,
                                                                       double * y_new, double * f_new, double * fsal)
{
  try
  {
    Stepper & S = *static_cast<Stepper *>(s);
    const int code = ros34pw2_step(S, io, y, f, rc, y_new, f_new);
    if (code == 0)
      copy_step_end(S, fsal);
    return code;
  }
  catch (const std::exception &)
  {
    return 3;
  }
}

__attribute__((visibility("default"))) void flier_stepper_destroy(void * s)
{
  delete static_cast<Stepper *>(s);
}

__attribute__((visibility("default"))) void flier_kernel_destroy(void * k)
{
  delete static_cast<Kernel *>(k);
}
}
