// pybind11 layer over the virtual winch's CAN node (cpp/sim/hil_node.hpp): conversions only.
// The Python hosts (`pywinch plant`, `pywinch simulate`) move frames between this node and a
// python-can bus or log writer; everything the node does with them happens in C++.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <string>
#include <vector>

#include "bindings/convert.hpp"
#include "can/codec_table.hpp"
#include "plant/faults.hpp"
#include "plant/params.hpp"
#include "plant/profile.hpp"
#include "sim/hil_node.hpp"

namespace py = pybind11;
namespace wc = pywinch::can;
namespace wp = pywinch::plant;
namespace ws = pywinch::sim;

namespace {

ws::NodeConfig make_config(const py::dict& params, const py::object& seed, bool noise,
                           const py::dict& profile, const std::vector<wp::FaultSpec>& faults,
                           bool allow_fault_injection, bool stop_on_alarm,
                           bool allow_commands) {
  ws::NodeConfig cfg;
  cfg.params = pywinch::bindings::params_from_dict(params);
  cfg.seed = pywinch::bindings::seed(seed);
  cfg.noise = noise;
  cfg.profile = pywinch::bindings::profile_from_dict(profile);
  for (const wp::FaultSpec& f : faults) wp::check_fault(f);
  cfg.faults = faults;
  cfg.options.allow_fault_injection = allow_fault_injection;
  cfg.options.stop_on_alarm = stop_on_alarm;
  cfg.options.allow_commands = allow_commands;
  return cfg;
}

py::bytes frame_bytes(const ws::CanFrame& f) {
  return py::bytes(reinterpret_cast<const char*>(f.data.data()), f.len);
}

py::dict latency(const ws::LatencySummary& s) {
  py::dict d;
  d["p50_us"] = s.p50_us;
  d["p99_us"] = s.p99_us;
  d["max_us"] = s.max_us;
  d["count"] = s.count;
  return d;
}

class PyNode {
 public:
  PyNode(const py::dict& params, const py::object& seed, bool noise, const py::dict& profile,
         const std::vector<wp::FaultSpec>& faults, bool allow_fault_injection,
         bool stop_on_alarm, bool allow_commands)
      : node_(make_config(params, seed, noise, profile, faults, allow_fault_injection,
                          stop_on_alarm, allow_commands)) {}

  py::list tick() {
    const std::vector<ws::CanFrame>* frames = nullptr;
    {
      py::gil_scoped_release release;
      frames = &node_.tick();
    }
    py::list out;
    for (const ws::CanFrame& f : *frames) out.append(py::make_tuple(f.id, f.is_extended, frame_bytes(f)));
    return out;
  }

  std::string handle_frame(std::uint32_t id, bool is_extended, const py::bytes& data) {
    const std::string raw = data;
    return ws::rx_result_name(node_.handle_frame(
        id, is_extended, reinterpret_cast<const std::uint8_t*>(raw.data()), raw.size()));
  }

  void record_send(std::uint32_t id, bool is_extended, bool ok) {
    ws::CanFrame f;
    f.id = id;
    f.is_extended = is_extended;
    const wc::MessageCodec* m = wc::find_message(id, is_extended);
    f.message = m != nullptr ? static_cast<int>(m - wc::kMessages) : -1;
    node_.record_send(f, ok);
  }

  py::dict run_unpaced(long n_ticks, bool with_fault_frames) {
    if (n_ticks < 0) throw py::value_error("n_ticks must be >= 0");
    std::vector<ws::TimedFrame> frames;
    {
      py::gil_scoped_release release;
      node_.run_unpaced(n_ticks, with_fault_frames, &frames);
    }
    const auto n = static_cast<py::ssize_t>(frames.size());
    py::array_t<double> t({n});
    py::array_t<std::uint32_t> id({n});
    py::array_t<bool> ext({n});
    py::array_t<std::uint8_t> len({n});
    py::array_t<std::uint8_t> data({n, static_cast<py::ssize_t>(8)});
    auto tt = t.mutable_unchecked<1>();
    auto ii = id.mutable_unchecked<1>();
    auto ee = ext.mutable_unchecked<1>();
    auto ll = len.mutable_unchecked<1>();
    auto dd = data.mutable_unchecked<2>();
    for (py::ssize_t k = 0; k < n; ++k) {
      const ws::TimedFrame& f = frames[static_cast<std::size_t>(k)];
      tt(k) = f.time;
      ii(k) = f.frame.id;
      ee(k) = f.frame.is_extended;
      ll(k) = f.frame.len;
      for (py::ssize_t b = 0; b < 8; ++b) dd(k, b) = f.frame.data[static_cast<std::size_t>(b)];
    }
    py::dict d;
    d["time"] = t;
    d["id"] = id;
    d["is_extended"] = ext;
    d["len"] = len;
    d["data"] = data;
    return d;
  }

  py::list take_events() {
    py::list out;
    for (const ws::NodeEvent& e : node_.take_events()) out.append(py::make_tuple(e.time, e.warning, e.text));
    return out;
  }

  py::dict stats() const {
    const ws::NodeStats s = node_.stats();
    py::dict d;
    d["ticks"] = s.ticks;
    d["overruns"] = s.overruns;
    d["work"] = latency(s.work);
    d["late"] = latency(s.late);
    d["window_work"] = latency(s.window_work);
    d["window_late"] = latency(s.window_late);
    d["frames_sent"] = s.frames_sent;
    d["send_errors"] = s.send_errors;
    py::dict sent, rx_msg, rx;
    for (std::size_t i = 0; i < wc::kMessageCount; ++i) {
      if (s.sent_per_message[i] > 0) sent[py::str(wc::kMessages[i].name)] = s.sent_per_message[i];
      if (s.rx_per_message[i] > 0) rx_msg[py::str(wc::kMessages[i].name)] = s.rx_per_message[i];
    }
    for (std::size_t r = 0; r < s.rx_by_result.size(); ++r) {
      rx[py::str(ws::rx_result_name(static_cast<ws::RxResult>(r)))] = s.rx_by_result[r];
    }
    d["sent_per_message"] = sent;
    d["rx_frames"] = s.rx_frames;
    d["rx_ignored"] = s.rx_ignored();
    d["rx_by_result"] = rx;
    d["rx_per_message"] = rx_msg;
    d["rx_dropped"] = s.rx_dropped;
    py::dict cmd;
    cmd["received"] = s.commands.received;
    cmd["accepted"] = s.commands.accepted;
    cmd["not_allowed"] = s.commands.not_allowed;
    cmd["out_of_range"] = s.commands.out_of_range;
    cmd["rejected"] = s.commands.rejected;
    cmd["duplicate"] = s.commands.duplicate;
    d["commands"] = cmd;
    return d;
  }

  py::list schedule() const {
    py::list out;
    for (const auto& [idx, period] : node_.schedule()) {
      const wc::MessageCodec& m = wc::kMessages[idx];
      out.append(py::make_tuple(m.name, m.frame_id, period));
    }
    return out;
  }

  ws::HilNode node_;
};

}  // namespace

void bind_node(py::module_& m) {
  py::class_<PyNode>(m, "PlantNode",
                     "The virtual winch as a CAN node (cpp/sim/hil_node.hpp), transport-free.")
      .def(py::init<const py::dict&, const py::object&, bool, const py::dict&,
                    const std::vector<wp::FaultSpec>&, bool, bool, bool>(),
           py::arg("params"), py::arg("seed"), py::arg("noise"), py::arg("profile"),
           py::arg("faults"), py::arg("allow_fault_injection") = false,
           py::arg("stop_on_alarm") = false, py::arg("allow_commands") = false)
      .def("tick", &PyNode::tick,
           "Step one tick; the frames due now as (id, is_extended, data), lowest id first.")
      .def("handle_frame", &PyNode::handle_frame, py::arg("id"), py::arg("is_extended"),
           py::arg("data"), "Act on a received frame; returns what was done with it.")
      .def("record_timing",
           [](PyNode& n, double work, double late, bool overrun) {
             n.node_.record_timing(work, late, overrun);
           },
           py::arg("work_s"), py::arg("late_s"), py::arg("overrun"))
      .def("record_send", &PyNode::record_send, py::arg("id"), py::arg("is_extended"),
           py::arg("ok"))
      .def("record_rx_dropped",
           [](PyNode& n, std::uint64_t k) { n.node_.record_rx_dropped(k); }, py::arg("n"))
      .def("run_unpaced", &PyNode::run_unpaced, py::arg("n_ticks"),
           py::arg("with_fault_frames") = true,
           "Step n ticks unpaced; every frame with its plant time as numpy arrays.")
      .def("take_events", &PyNode::take_events, "Events since the last call: (time, warning, text).")
      .def("stats", &PyNode::stats)
      .def("summary", [](const PyNode& n) { return n.node_.summary(); })
      .def("schedule", &PyNode::schedule, "Messages sent: (name, frame_id, period in ticks).")
      .def_property_readonly("state",
                             [](const PyNode& n) { return ws::drive_state_name(n.node_.state()); })
      .def_property_readonly("alarm_stop", [](const PyNode& n) { return n.node_.alarm_stop(); })
      .def_property_readonly("time", [](const PyNode& n) { return n.node_.time(); })
      .def_property_readonly("ticks", [](const PyNode& n) { return n.node_.plant().ticks(); })
      .def_property_readonly("tick_s", [](const PyNode& n) { return n.node_.config().params.tick; })
      .def("measurements", [](const PyNode& n) {
        const auto& a = n.node_.plant().measurements();
        return std::vector<double>(a.begin(), a.end());
      })
      .def_property_readonly("command_limits",
                             [](const PyNode& n) {
                               const ws::CommandLimits& l = n.node_.command_limits();
                               py::dict d;
                               d["min_depth"] = l.min_depth;
                               d["max_depth"] = l.max_depth;
                               d["max_speed"] = l.max_speed;
                               d["max_payload_mass"] = l.max_payload_mass;
                               return d;
                             })
      .def_property_readonly("active_faults",
                             [](const PyNode& n) { return n.node_.plant().active_faults(); })
      .def_static("fault_inject_frame",
                  [](const wp::FaultSpec& spec, double delay) {
                    wp::check_fault(spec);
                    return frame_bytes(ws::HilNode::fault_inject_frame(spec, delay));
                  },
                  py::arg("spec"), py::arg("delay"),
                  "The fault-injection frame's data for a fault, `delay` s after receipt.");
}
