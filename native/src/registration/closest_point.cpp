// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/registration/closest_point.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace facesketch {

namespace {

constexpr int kLeafSize = 4;

double box_distance2(const Eigen::Vector3d& p, const Eigen::Vector3d& lo,
                     const Eigen::Vector3d& hi) {
  const Eigen::Vector3d d = (lo - p).cwiseMax(p - hi).cwiseMax(0.0);
  return d.squaredNorm();
}

/// The parameter t in [0, 1] of the closest point on an edge: num / den clamped (Ericson,
/// Real-Time Collision Detection 5.1.5: d1 / (d1 - d3) on AB, d2 / (d2 - d6) on AC,
/// (d4 - d3) / ((d4 - d3) + (d5 - d6)) on BC; a degenerate triangle's edge u -> v:
/// (p - u) . (v - u) / |v - u|^2); 0 when den is not positive (a zero-length edge).
double edge_parameter(double num, double den) {
  return den > 0 ? std::clamp(num / den, 0.0, 1.0) : 0.0;
}

/// Ericson's vertex- and edge-region tests at one corner X of the triangle A X Y (X = B with
/// Y = C, or X = C with Y = B), from dx = (X - A).(p - A), dy = (Y - A).(p - A),
/// ex = (X - A).(p - X) and ey = (Y - A).(p - X). ``hit``: the closest point is A + t (X - A)
/// (t = 1: the vertex region of X; t in [0, 1]: the edge AX); else ``v`` = dx ey - ex dy is the
/// barycentric numerator Ericson calls vc (X = B) or vb (X = C), for the face region.
struct CornerRegion {
  bool hit;
  double t;
  double v;
};

CornerRegion corner_region(double dx, double dy, double ex, double ey) {
  if (ex >= 0 && ey <= ex) return {true, 1.0, 0.0};  // vertex X
  const double v = dx * ey - ex * dy;
  if (v <= 0 && dx >= 0 && ex <= 0) return {true, edge_parameter(dx, dx - ex), v};  // edge AX
  return {false, 0.0, v};
}

// A zero-area triangle (collinear or repeated corners): the best point of its three edges.
Eigen::Vector3d degenerate_barycentric(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                       const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  Eigen::Vector3d best(1, 0, 0);
  double best_d2 = (p - a).squaredNorm();
  auto edge = [&](const Eigen::Vector3d& u, const Eigen::Vector3d& v, int iu, int iv) {
    const Eigen::Vector3d e = v - u;
    const double len2 = e.squaredNorm();
    const double t = edge_parameter(e.dot(p - u), len2);
    const double d2e = (u + t * e - p).squaredNorm();
    if (d2e < best_d2) {
      best_d2 = d2e;
      best.setZero();
      best[iu] = 1 - t;
      best[iv] = t;
    }
  };
  edge(a, b, 0, 1);
  edge(a, c, 0, 2);
  edge(b, c, 1, 2);
  return best;
}

}  // namespace

Eigen::Vector3d closest_point_barycentric(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                          const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  // Ericson's regions assume a proper triangle; a (near) zero area breaks the edge tests
  if (ab.cross(ac).squaredNorm() <= 1e-24 * ab.squaredNorm() * ac.squaredNorm() ||
      ab.squaredNorm() == 0 || ac.squaredNorm() == 0)
    return degenerate_barycentric(p, a, b, c);
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return {1, 0, 0};  // vertex A
  const Eigen::Vector3d bp = p - b, cp = p - c;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  const CornerRegion at_b = corner_region(d1, d2, d3, d4);  // vertex B or edge AB
  if (at_b.hit) return {1 - at_b.t, at_b.t, 0};
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  const CornerRegion at_c = corner_region(d2, d1, d6, d5);  // vertex C or edge AC
  if (at_c.hit) return {1 - at_c.t, 0, at_c.t};
  const double vc = at_b.v, vb = at_c.v;
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {  // edge BC
    const double t = edge_parameter(d4 - d3, (d4 - d3) + (d5 - d6));
    return {0, 1 - t, t};
  }
  const double den = va + vb + vc;
  const double v = vb / den, w = vc / den;
  return {1 - v - w, v, w};  // inside the face
}

TriangleMeshClosestPoint::TriangleMeshClosestPoint(const Eigen::Ref<const MatrixX3d>& vertices,
                                                   const Eigen::Ref<const MatrixX3i>& triangles)
    : verts_(vertices), tris_(triangles) {
  if (tris_.rows() < 1) throw std::invalid_argument("closest point: the mesh has no triangles");
  if (!verts_.allFinite()) throw std::invalid_argument("closest point: vertices must be finite");
  const int nv = static_cast<int>(verts_.rows());
  if (tris_.minCoeff() < 0 || tris_.maxCoeff() >= nv)
    throw std::invalid_argument("closest point: a triangle index is outside [0, " +
                                std::to_string(nv) + ")");
  const int nf = static_cast<int>(tris_.rows());
  order_.resize(nf);
  centroid_.resize(nf);
  for (int f = 0; f < nf; ++f) {
    order_[f] = f;
    centroid_[f] =
        (verts_.row(tris_(f, 0)) + verts_.row(tris_(f, 1)) + verts_.row(tris_(f, 2))).transpose() /
        3.0;
  }
  nodes_.reserve(2 * static_cast<size_t>(nf) / kLeafSize + 2);
  build(0, nf);
}

int TriangleMeshClosestPoint::build(int first, int count) {
  const int id = static_cast<int>(nodes_.size());
  nodes_.emplace_back();
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  Eigen::Vector3d clo = lo, chi = hi;
  for (int i = first; i < first + count; ++i) {
    const int f = order_[i];
    for (int j = 0; j < 3; ++j) {
      const Eigen::Vector3d v = verts_.row(tris_(f, j)).transpose();
      lo = lo.cwiseMin(v);
      hi = hi.cwiseMax(v);
    }
    clo = clo.cwiseMin(centroid_[f]);
    chi = chi.cwiseMax(centroid_[f]);
  }
  nodes_[id].lo = lo;
  nodes_[id].hi = hi;
  if (count <= kLeafSize) {
    nodes_[id].first = first;
    nodes_[id].count = count;
    return id;
  }
  int axis = 0;
  (chi - clo).maxCoeff(&axis);
  const int mid = first + count / 2;
  std::nth_element(order_.begin() + first, order_.begin() + mid, order_.begin() + first + count,
                   [&](int x, int y) {
                     return centroid_[x][axis] < centroid_[y][axis] ||
                            (centroid_[x][axis] == centroid_[y][axis] && x < y);
                   });
  const int left = build(first, mid - first);
  const int right = build(mid, first + count - mid);
  nodes_[id].left = left;
  nodes_[id].right = right;
  return id;
}

void TriangleMeshClosestPoint::nearest(const Eigen::Vector3d& p, int& best_tri, double& best_d2,
                                       Eigen::Vector3d& best_bary) const {
  int stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& node = nodes_[stack[--top]];
    if (box_distance2(p, node.lo, node.hi) > best_d2) continue;
    if (node.left < 0) {
      for (int i = node.first; i < node.first + node.count; ++i) {
        const int f = order_[i];
        const Eigen::Vector3d a = verts_.row(tris_(f, 0)).transpose();
        const Eigen::Vector3d b = verts_.row(tris_(f, 1)).transpose();
        const Eigen::Vector3d c = verts_.row(tris_(f, 2)).transpose();
        const Eigen::Vector3d w = closest_point_barycentric(p, a, b, c);
        const double d2 = (w[0] * a + w[1] * b + w[2] * c - p).squaredNorm();
        if (d2 < best_d2 || (d2 == best_d2 && f < best_tri)) {
          best_d2 = d2;
          best_tri = f;
          best_bary = w;
        }
      }
      continue;
    }
    const Node& l = nodes_[node.left];
    const Node& r = nodes_[node.right];
    const double dl = box_distance2(p, l.lo, l.hi), dr = box_distance2(p, r.lo, r.hi);
    // push the farther child first so the nearer one is searched first
    if (dl <= dr) {
      if (dr <= best_d2) stack[top++] = node.right;
      if (dl <= best_d2) stack[top++] = node.left;
    } else {
      if (dl <= best_d2) stack[top++] = node.left;
      if (dr <= best_d2) stack[top++] = node.right;
    }
  }
}

ClosestPoints TriangleMeshClosestPoint::query(const Eigen::Ref<const MatrixX3d>& queries) const {
  if (!queries.allFinite())
    throw std::invalid_argument("closest point: query points must be finite");
  const Eigen::Index n = queries.rows();
  ClosestPoints out;
  out.points.resize(n, 3);
  out.triangles.resize(n);
  out.barycentric.resize(n, 3);
  out.distances.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d p = queries.row(i).transpose();
    int tri = std::numeric_limits<int>::max();
    double d2 = std::numeric_limits<double>::infinity();
    Eigen::Vector3d w(1, 0, 0);
    nearest(p, tri, d2, w);
    const int f = tri;
    const Eigen::Vector3d q = w[0] * verts_.row(tris_(f, 0)).transpose() +
                              w[1] * verts_.row(tris_(f, 1)).transpose() +
                              w[2] * verts_.row(tris_(f, 2)).transpose();
    out.points.row(i) = q.transpose();
    out.triangles[i] = f;
    out.barycentric.row(i) = w.transpose();
    out.distances[i] = (q - p).norm();
  }
  return out;
}

}  // namespace facesketch
