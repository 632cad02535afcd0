// SPDX-License-Identifier: GPL-3.0-or-later
#include <stdexcept>
#include <string>

#include "../bindings.h"
#include "facesketch/registration/closest_point.h"
#include "facesketch/registration/sparse_spd_solver.h"

namespace facesketch::python {

namespace {

using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;
using IntArray = py::array_t<int, py::array::c_style | py::array::forcecast>;

// A #N by 3 array (N may be 0) as an Eigen map; `name` for the error.
template <typename T>
Eigen::Map<const Eigen::Matrix<T, Eigen::Dynamic, 3, Eigen::RowMajor>> rows3(
    const py::array_t<T, py::array::c_style | py::array::forcecast>& a, const char* name) {
  if (a.ndim() != 2 || a.shape(1) != 3)
    throw std::invalid_argument(std::string(name) + " must be N by 3");
  return {a.data(), static_cast<Eigen::Index>(a.shape(0)), 3};
}

template <typename T>
Eigen::Map<const Eigen::Matrix<T, Eigen::Dynamic, 1>> vec(
    const py::array_t<T, py::array::c_style | py::array::forcecast>& a, const char* name) {
  if (a.ndim() != 1) throw std::invalid_argument(std::string(name) + " must be 1-D");
  return {a.data(), static_cast<Eigen::Index>(a.shape(0))};
}

}  // namespace

void bind_registration(py::module_& m) {
  py::class_<TriangleMeshClosestPoint>(
      m, "TriangleMeshClosestPoint",
      "Exact closest points on a triangle mesh (a bounding-volume hierarchy over the "
      "triangles, exact point-triangle distance).")
      .def(py::init([](const DoubleArray& vertices, const IntArray& triangles) {
             return new TriangleMeshClosestPoint(rows3(vertices, "vertices"),
                                                 rows3(triangles, "triangles"));
           }),
           py::arg("vertices"), py::arg("triangles"),
           "vertices: V by 3 float64; triangles: F by 3 int (F >= 1) indices into them. Raises "
           "ValueError on an index out of range, non-finite vertices or no triangles.")
      .def(
          "query",
          [](const TriangleMeshClosestPoint& self, const DoubleArray& points) {
            auto q = rows3(points, "points");
            ClosestPoints r;
            {
              py::gil_scoped_release release;
              r = self.query(q);
            }
            return py::make_tuple(py::cast(std::move(r.points)), py::cast(std::move(r.triangles)),
                                  py::cast(std::move(r.barycentric)),
                                  py::cast(std::move(r.distances)));
          },
          py::arg("points"),
          "For points (N by 3): (closest point N by 3, triangle N int32, barycentric weights "
          "N by 3, distance N). Raises ValueError on non-finite points.")
      .def_property_readonly("triangle_count", &TriangleMeshClosestPoint::triangle_count);

  py::class_<SparseSpdSolver>(
      m, "SparseSpdSolver",
      "Solves (s M^T M + diag(d)) X = B for one sparse M and many s, d (Eigen SimplicialLDLT; "
      "M^T M and the ordering computed once): the normal equations of the non-rigid ICP.")
      .def(py::init([](int row_count, int n, const IntArray& rows, const IntArray& cols,
                       const DoubleArray& values) {
             return new SparseSpdSolver(row_count, n, vec(rows, "rows"), vec(cols, "cols"),
                                        vec(values, "values"));
           }),
           py::arg("row_count"), py::arg("n"), py::arg("rows"), py::arg("cols"), py::arg("values"),
           "M (row_count by n) from triplets rows, cols, values (length K each; duplicates "
           "summed). Raises ValueError on mismatched lengths, an index out of range or "
           "non-finite values.")
      .def(
          "factorize",
          [](SparseSpdSolver& self, double stiffness, const DoubleArray& diagonal) {
            auto d = vec(diagonal, "diagonal");
            py::gil_scoped_release release;
            self.factorize(stiffness, d);
          },
          py::arg("stiffness"), py::arg("diagonal"),
          "Factor stiffness * M^T M + diag(diagonal) (n). Raises ValueError on negative or "
          "non-finite input, Error if the matrix is not positive definite.")
      .def(
          "solve",
          [](const SparseSpdSolver& self, const DoubleArray& rhs) {
            if (rhs.ndim() != 2 && rhs.ndim() != 1)
              throw std::invalid_argument("rhs must be n or n by k");
            const Eigen::Index k = rhs.ndim() == 2 ? rhs.shape(1) : 1;
            Eigen::Map<const MatrixXdR> b(rhs.data(), rhs.shape(0), k);
            MatrixXdR x;
            {
              py::gil_scoped_release release;
              x = self.solve(b);
            }
            if (rhs.ndim() == 1) return py::cast(Eigen::VectorXd(x.col(0)));
            return py::cast(std::move(x));
          },
          py::arg("rhs"),
          "X (n by k, or n) for B (n by k, or n) with the last factorisation. Raises Error "
          "before the first factorize, ValueError on a wrong row count or non-finite B.")
      .def(
          "normal_product",
          [](const SparseSpdSolver& self, const DoubleArray& x) {
            if (x.ndim() != 2) throw std::invalid_argument("x must be n by k");
            Eigen::Map<const MatrixXdR> xm(x.data(), x.shape(0), x.shape(1));
            return self.normal_product(xm);
          },
          py::arg("x"), "M^T M x for x (n by k).")
      .def_property_readonly("size", &SparseSpdSolver::size);
}

}  // namespace facesketch::python
