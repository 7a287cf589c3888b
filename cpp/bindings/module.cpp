// pywinch._core: the thin pybind11 layer over the C++ core. No logic lives here: it converts
// between Python objects and the core's types and maps C++ exceptions to Python ones.
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstring>
#include <string>
#include <vector>

#include "bindings/errors.hpp"
#include "can/codec_table.hpp"
#include "sim/cvode_integrator.hpp"

namespace py = pybind11;
namespace wc = pywinch::can;
namespace ws = pywinch::sim;

namespace {

const wc::MessageCodec& message_or_throw(const std::string& name) {
  const wc::MessageCodec* m = wc::find_message(name);
  if (m == nullptr) throw py::key_error("no message '" + name + "' in the DBC");
  return *m;
}

// Which signals a frame of `m` carries, given its multiplexer value (-1: not multiplexed).
bool signal_present(const wc::SignalInfo& s, int mux_value) {
  return s.mux_id < 0 || s.mux_id == mux_value;
}

int multiplexer_value(const wc::MessageCodec& m, const std::vector<double>& values) {
  for (std::size_t i = 0; i < m.signal_count; ++i) {
    if (m.signals[i].is_multiplexer) return static_cast<int>(values[i]);
  }
  return -1;
}

py::bytes codec_pack(const std::string& name, const py::dict& physical) {
  const wc::MessageCodec& m = message_or_throw(name);
  std::vector<double> values(m.signal_count, 0.0);
  for (auto item : physical) {
    const auto key = py::cast<std::string>(item.first);
    const int idx = wc::signal_index(m, key);
    if (idx < 0) throw py::key_error("message " + name + " has no signal '" + key + "'");
    values[static_cast<std::size_t>(idx)] = py::cast<double>(item.second);
  }
  std::uint8_t buf[64] = {0};
  const int rc = m.pack(values.data(), buf, sizeof(buf));
  if (rc < 0) throw py::value_error("pack of " + name + " failed (" + std::to_string(rc) + ")");
  return py::bytes(reinterpret_cast<const char*>(buf), static_cast<std::size_t>(rc));
}

py::dict codec_unpack(const std::string& name, const py::bytes& data) {
  const wc::MessageCodec& m = message_or_throw(name);
  const std::string raw = data;
  std::vector<double> values(m.signal_count, 0.0);
  const int rc = m.unpack(reinterpret_cast<const std::uint8_t*>(raw.data()), raw.size(),
                          values.data());
  if (rc < 0) {
    throw py::value_error("unpack of " + name + " failed (" + std::to_string(rc) + ")");
  }
  const int mux = multiplexer_value(m, values);
  py::dict out;
  for (std::size_t i = 0; i < m.signal_count; ++i) {
    if (signal_present(m.signals[i], mux)) out[py::str(m.signals[i].name)] = values[i];
  }
  return out;
}

py::list codec_messages() {
  py::list out;
  for (std::size_t i = 0; i < wc::kMessageCount; ++i) {
    const wc::MessageCodec& m = wc::kMessages[i];
    py::list signals;
    for (std::size_t k = 0; k < m.signal_count; ++k) {
      signals.append(py::make_tuple(m.signals[k].name, m.signals[k].mux_id,
                                    m.signals[k].is_multiplexer));
    }
    out.append(py::make_tuple(m.name, m.frame_id, m.is_extended, m.length, signals));
  }
  return out;
}

// Integrator over a Python right-hand side: for tests and for comparing against the C++
// models; the plant itself integrates a C++ right-hand side.
class PyCvode {
 public:
  PyCvode(py::function rhs, py::array_t<double> y0, double t0, double rtol,
          py::array_t<double> atol, double max_step)
      : n_(static_cast<std::size_t>(y0.size())) {
    ws::CvodeOptions opts;
    opts.rtol = rtol;
    opts.atol.assign(atol.data(), atol.data() + atol.size());
    opts.max_step = max_step;
    const std::size_t n = n_;
    auto f = [rhs, n](double t, const double* y, double* ydot) -> int {
      py::array_t<double> yv(static_cast<py::ssize_t>(n), y);
      py::array_t<double> r = rhs(t, yv);
      if (static_cast<std::size_t>(r.size()) != n) {
        throw py::value_error("rhs returned " + std::to_string(r.size()) +
                              " values, expected " + std::to_string(n));
      }
      std::memcpy(ydot, r.data(), n * sizeof(double));
      return 0;
    };
    integ_ = std::make_unique<ws::CvodeIntegrator>(n_, f, opts, t0, y0.data());
  }
  py::array_t<double> advance_to(double t_out) {
    py::array_t<double> y(static_cast<py::ssize_t>(n_));
    integ_->advance_to(t_out, y.mutable_data());
    return y;
  }
  void reinit(double t, py::array_t<double> y) {
    if (static_cast<std::size_t>(y.size()) != n_) throw py::value_error("state size mismatch");
    integ_->reinit(t, y.data());
  }
  double time() const { return integ_->time(); }
  py::dict stats() const {
    const ws::CvodeStats s = integ_->stats();
    py::dict d;
    d["steps"] = s.steps;
    d["rhs_evals"] = s.rhs_evals;
    d["jac_evals"] = s.jac_evals;
    d["rhs_evals_jac"] = s.rhs_evals_jac;
    d["nonlinear_iters"] = s.nonlinear_iters;
    d["nonlinear_conv_fails"] = s.nonlinear_conv_fails;
    d["error_test_fails"] = s.error_test_fails;
    d["reinits"] = s.reinits;
    d["last_order"] = s.last_order;
    d["last_step"] = s.last_step;
    return d;
  }

 private:
  std::size_t n_;
  std::unique_ptr<ws::CvodeIntegrator> integ_;
};

}  // namespace

void bind_spec(py::module_& m);   // spec_bindings.cpp
void bind_plant(py::module_& m);  // plant_bindings.cpp
void bind_node(py::module_& m);   // node_bindings.cpp

PYBIND11_MODULE(_core, m) {
  m.doc() = "pywinch C++ core: generated CAN codecs, the CVODE integrator and the winch plant";
  m.attr("__version__") = PYWINCH_VERSION;
  // The hash of the sources and toolchain this module was built from (CMakeLists.txt).
  m.attr("build_id") = PYWINCH_BUILD_ID;
  m.attr("sundials_version") = ws::CvodeIntegrator::sundials_version();

  py::register_exception<ws::CvodeError>(m, "CvodeError",
                                         pywinch::bindings::error_bases(PyExc_RuntimeError));

  m.def("codec_messages", &codec_messages,
        "Messages of the generated codec: (name, frame_id, is_extended, length, "
        "[(signal, mux_id, is_multiplexer)]).");
  m.def("codec_pack", &codec_pack, py::arg("message"), py::arg("physical"),
        "Encode physical signal values with the generated C codec; missing signals are 0.");
  m.def("codec_unpack", &codec_unpack, py::arg("message"), py::arg("data"),
        "Decode a frame with the generated C codec to physical signal values.");

  py::class_<PyCvode>(m, "Cvode", "CVODE BDF/Newton/dense over a Python right-hand side.")
      .def(py::init<py::function, py::array_t<double>, double, double, py::array_t<double>,
                    double>(),
           py::arg("rhs"), py::arg("y0"), py::arg("t0") = 0.0, py::arg("rtol") = 1e-6,
           py::arg("atol"), py::arg("max_step") = 0.0)
      .def("advance_to", &PyCvode::advance_to, py::arg("t_out"))
      .def("reinit", &PyCvode::reinit, py::arg("t"), py::arg("y"))
      .def_property_readonly("time", &PyCvode::time)
      .def("stats", &PyCvode::stats);

  bind_spec(m);
  bind_plant(m);
  bind_node(m);
}
