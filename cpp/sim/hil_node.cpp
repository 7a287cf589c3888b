// The virtual winch as a CAN node: see hil_node.hpp.
#include "sim/hil_node.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <optional>
#include <stdexcept>

#include "can/codec_table.hpp"
#include "can/contract.hpp"
#include "plant/sensors.hpp"

namespace pywinch::sim {

namespace {

namespace wc = pywinch::can;
namespace wp = pywinch::plant;
namespace msg = pywinch::can::msg;
namespace val = pywinch::can::val;

__attribute__((format(printf, 1, 2))) std::string strf(const char* fmt, ...) {
  char buf[512];
  va_list ap;
  va_start(ap, fmt);
  const int n = std::vsnprintf(buf, sizeof(buf), fmt, ap);
  va_end(ap);
  if (n < 0) return std::string(fmt);
  return std::string(buf, std::min(static_cast<std::size_t>(n), sizeof(buf) - 1));
}

// The DBC nodes whose cyclic messages the virtual winch sends (besides HIL_PlantStats).
constexpr const char* kPlantNodes[] = {wc::node::Drive, wc::node::DrumEncoder,
                                       wc::node::BearingSensor1, wc::node::BearingSensor2,
                                       wc::node::DepthSensor};
// The three drive frames of one drive tick share one sample counter (DBC comments).
constexpr std::size_t kDriveSampleMessages[] = {msg::Drive_Currents::index,
                                                msg::Drive_Voltages::index,
                                                msg::Drive_RotorEncoder::index};

constexpr int index_of(std::size_t message) { return static_cast<int>(message); }

bool is_plant_sender(const char* sender) {
  for (const char* n : kPlantNodes) {
    if (std::string_view(sender) == n) return true;
  }
  return false;
}

double clamp_to(const wc::SignalInfo& s, double v) {
  if (!std::isfinite(v)) v = 0.0;
  return std::clamp(v, s.minimum, s.maximum);
}

// Is v inside the signal's DBC range (with a tolerance for the decoded value of a raw
// boundary, e.g. 65535 * 0.01 = 655.3500000000001)?
bool in_range(const wc::SignalInfo& s, double v) {
  if (!std::isfinite(v)) return false;
  const double tol = 1e-9 * std::max({1.0, std::fabs(s.minimum), std::fabs(s.maximum)});
  return v >= s.minimum - tol && v <= s.maximum + tol;
}

LatencySummary summarize(const std::vector<float>& window) {
  LatencySummary s;
  if (window.empty()) return s;
  std::vector<float> w = window;
  auto at = [&w](double q) {
    const auto k = static_cast<std::ptrdiff_t>(
        std::min<double>(static_cast<double>(w.size() - 1), std::floor(q * static_cast<double>(w.size()))));
    std::nth_element(w.begin(), w.begin() + k, w.end());
    return static_cast<double>(w[static_cast<std::size_t>(k)]);
  };
  s.p50_us = at(0.5);
  s.p99_us = at(0.99);
  s.max_us = static_cast<double>(*std::max_element(w.begin(), w.end()));
  s.count = static_cast<long>(w.size());
  return s;
}

}  // namespace

const char* drive_state_name(DriveState s) {
  const char* name = wc::label(s);
  return name != nullptr ? name : "?";
}

const char* rx_result_name(RxResult r) {
  switch (r) {
    case RxResult::accepted: return "accepted";
    case RxResult::duplicate: return "duplicate";
    case RxResult::not_for_plant: return "not for the plant";
    case RxResult::unknown_id: return "unknown id";
    case RxResult::wrong_length: return "wrong length";
    case RxResult::out_of_range: return "out of range";
    case RxResult::not_allowed: return "fault injection not allowed";
    case RxResult::rejected: return "rejected by the plant";
    case RxResult::command_not_allowed: return "commands not allowed";
  }
  return "?";
}


// ---- latency histogram ----------------------------------------------------------------------

namespace {
constexpr std::size_t kFineBins = 65536;    // 1 µs bins: 0 … 65,535 µs
constexpr std::size_t kCoarseBins = 10000;  // then 1 ms bins up to 10 s, then one overflow bin
}  // namespace

LatencyHistogram::LatencyHistogram() : bins_(kFineBins + kCoarseBins + 1, 0) {}

void LatencyHistogram::add(double us) {
  if (!std::isfinite(us) || us < 0.0) us = 0.0;
  std::size_t bin = 0;
  if (us < static_cast<double>(kFineBins)) {
    bin = static_cast<std::size_t>(us);
  } else {
    const double ms = (us - static_cast<double>(kFineBins)) / 1000.0;
    bin = kFineBins + static_cast<std::size_t>(std::min(ms, static_cast<double>(kCoarseBins)));
  }
  ++bins_[bin];
  ++count_;
  max_ = std::max(max_, us);
}

double LatencyHistogram::quantile(double q) const {
  if (count_ == 0) return 0.0;
  const auto target = std::max(1L, static_cast<long>(std::ceil(q * static_cast<double>(count_))));
  long seen = 0;
  for (std::size_t i = 0; i < bins_.size(); ++i) {
    seen += bins_[i];
    if (seen < target) continue;
    const double lower = i < kFineBins ? static_cast<double>(i)
                                       : static_cast<double>(kFineBins) +
                                             1000.0 * static_cast<double>(i - kFineBins);
    return std::min(lower, max_);
  }
  return max_;
}

std::uint64_t NodeStats::rx_ignored() const {
  return rx_by_result[static_cast<int>(RxResult::unknown_id)] +
         rx_by_result[static_cast<int>(RxResult::wrong_length)] +
         rx_by_result[static_cast<int>(RxResult::out_of_range)] +
         rx_by_result[static_cast<int>(RxResult::not_allowed)] +
         rx_by_result[static_cast<int>(RxResult::rejected)] +
         rx_by_result[static_cast<int>(RxResult::command_not_allowed)];
}

// ---- the node -------------------------------------------------------------------------------

// A sensor message: where each signal's value comes from.
struct HilNode::TxMessage {
  int message;
  long period;  // ticks
  enum Kind { sensor, status, stats } kind;
  std::vector<std::pair<int, int>> sources;  // (signal index, measurement index or -1: counter)
  double counter_modulus = 1.0;
};

HilNode::HilNode(const NodeConfig& config) : config_(config) {
  plant_ = std::make_unique<WinchPlant>(config_.params, config_.seed, config_.noise,
                                        config_.profile);
  reported_profile_ = static_cast<int>(config_.profile.kind);
  if (reported_profile_ > 5) throw std::invalid_argument("profile: not a DBC profile kind");
  for (const wp::FaultSpec& f : config_.faults) plant_->inject(f);
  std::stable_sort(config_.faults.begin(), config_.faults.end(),
                   [](const wp::FaultSpec& a, const wp::FaultSpec& b) { return a.onset < b.onset; });
  stats_message_ = index_of(msg::HIL_PlantStats::index);
  status_message_ = index_of(msg::Drive_Status::index);
  command_message_ = index_of(msg::HIL_Command::index);
  fault_message_ = index_of(msg::HIL_FaultInject::index);
  alarm_message_ = index_of(msg::GW_Alarm::index);
  stats_.sent_per_message.assign(wc::kMessageCount, 0);
  stats_.rx_per_message.assign(wc::kMessageCount, 0);
  build_tx_table();
  {
    // The limits a command set-point is checked against (hil_node.hpp, CommandLimits).
    const wp::Derived& d = plant_->derived();
    const wp::PlantParams& p = config_.params;
    limits_.min_depth = config_.profile.min_depth;
    limits_.max_depth = config_.profile.max_depth;
    // Back-EMF n_p ω_m ψ_R (α-β units) = U_max; payload speed = ω_m r_d / n.
    limits_.max_speed = d.U_max / (p.n_p * d.psi_R) * p.r_d / d.n;
    // T_max n / r_d = m g at standstill.
    limits_.max_payload_mass = d.T_max * d.n / (p.r_d * p.g);
  }
  window_work_.reserve(4096);
  window_late_.reserve(4096);
}

HilNode::~HilNode() = default;

void HilNode::build_tx_table() {
  const double tick = config_.params.tick;
  for (std::size_t i = 0; i < wc::kMessageCount; ++i) {
    const wc::MessageCodec& m = wc::kMessages[i];
    const bool stats = static_cast<int>(i) == stats_message_;
    if (!stats && !(is_plant_sender(m.sender) && m.send_type == wc::SendType::cyclic)) continue;
    if (m.cycle_time_ms <= 0) throw std::logic_error(std::string(m.name) + ": no cycle time");
    const double cycle = 1e-3 * m.cycle_time_ms;
    const long period = std::max(1L, std::lround(cycle / tick));
    if (std::fabs(static_cast<double>(period) * tick - cycle) > 1e-9 * cycle) {
      event(true, strf("%s: cycle time %d ms is not a multiple of the plant tick %g s; sent "
                       "every %ld ticks (%g ms)", m.name, m.cycle_time_ms, tick, period,
                       1e3 * static_cast<double>(period) * tick));
    }
    TxMessage tx{static_cast<int>(i), period,
                 stats ? TxMessage::stats
                       : (static_cast<int>(i) == status_message_ ? TxMessage::status
                                                                 : TxMessage::sensor),
                 {}, 1.0};
    if (tx.kind == TxMessage::sensor) {
      const wc::CounterInfo& counter = wc::kMessageCounters.at(i);
      for (std::size_t k = 0; k < m.signal_count; ++k) {
        const wc::SignalInfo& s = m.signals[k];
        int source = -2;
        for (int j = 0; j < wp::kMeasurementCount; ++j) {
          if (std::string_view(s.name) == wp::kMeasurementNames[static_cast<std::size_t>(j)]) source = j;
        }
        if (source == -2 && counter.signal == static_cast<int>(k)) {
          source = -1;
          tx.counter_modulus = static_cast<double>(1u << counter.bits);
        }
        if (source == -2) {
          throw std::logic_error(std::string(m.name) + "." + s.name +
                                 ": the plant has no value for this signal");
        }
        tx.sources.emplace_back(static_cast<int>(k), source);
      }
    }
    if (stats) {
      for (std::size_t k = 0; k < m.signal_count; ++k) {
        if (m.signals[k].is_multiplexer) stats_pages_ = static_cast<int>(m.signals[k].maximum) + 1;
      }
    }
    tx_.push_back(tx);
    schedule_.emplace_back(tx.message, tx.period);
  }
  // The shared drive sample counter needs the three drive frames on one period.
  long drive_period = -1;
  for (const std::size_t message : kDriveSampleMessages) {
    const int idx = index_of(message);
    for (const TxMessage& tx : tx_) {
      if (tx.message != idx) continue;
      if (drive_period >= 0 && tx.period != drive_period) {
        throw std::logic_error("the drive frames must share one cycle time");
      }
      drive_period = tx.period;
    }
  }
  // Lowest identifier first (arbitration order).
  std::sort(tx_.begin(), tx_.end(), [](const TxMessage& a, const TxMessage& b) {
    return wc::kMessages[a.message].frame_id < wc::kMessages[b.message].frame_id;
  });
}

void HilNode::event(bool warning, std::string text) {
  events_.push_back({plant_ ? plant_->time() : 0.0, warning, std::move(text)});
}

std::vector<NodeEvent> HilNode::take_events() {
  std::vector<NodeEvent> out;
  out.swap(events_);
  return out;
}

void HilNode::pack_signals(int message, const std::vector<std::pair<int, double>>& values,
                           CanFrame* frame) const {
  const wc::MessageCodec& m = wc::kMessages[message];
  double phys[32] = {0.0};
  for (const auto& [k, v] : values) phys[k] = clamp_to(m.signals[k], v);
  const int rc = m.pack(phys, frame->data.data(), frame->data.size());
  if (rc < 0) throw std::logic_error(std::string("pack of ") + m.name + " failed");
  frame->id = m.frame_id;
  frame->is_extended = m.is_extended;
  frame->len = static_cast<std::uint8_t>(rc);
  frame->message = message;
}

void HilNode::emit(const TxMessage& tx, std::vector<CanFrame>* out) {
  const wc::MessageCodec& m = wc::kMessages[tx.message];
  const long k = plant_->ticks();
  CanFrame f;
  if (tx.kind == TxMessage::sensor) {
    const auto& meas = plant_->measurements();
    double phys[32] = {0.0};
    // Counter: the number of frames of this period before this one (the drive frames of one
    // tick share it because they share the period), modulo the counter's range.
    const double count = static_cast<double>(k / tx.period - 1);
    for (const auto& [sig, source] : tx.sources) {
      const double v = source >= 0 ? meas[static_cast<std::size_t>(source)]
                                   : std::fmod(count, tx.counter_modulus);
      phys[sig] = clamp_to(m.signals[sig], v);
    }
    const int rc = m.pack(phys, f.data.data(), f.data.size());
    if (rc < 0) throw std::logic_error(std::string("pack of ") + m.name + " failed");
    f.id = m.frame_id;
    f.is_extended = m.is_extended;
    f.len = static_cast<std::uint8_t>(rc);
    f.message = tx.message;
  } else if (tx.kind == TxMessage::status) {
    const auto out_v = plant_->outputs();
    const bool stopped = state_ == DriveState::stopped ||
                         (state_ == DriveState::fault_stop && time() >= stop_end_);
    const double count = static_cast<double>(status_sent_++);
    using S = msg::Drive_Status;
    pack_signals(tx.message,
                 {{S::drive_counter, std::fmod(count, static_cast<double>(S::counter_modulus))},
                  {S::drive_state, static_cast<double>(state_)},
                  {S::drive_profile, stopped ? 0.0 : static_cast<double>(reported_profile_)},
                  {S::drive_alarm_stop, alarm_stop_ ? 1.0 : 0.0},
                  {S::drive_speed_setpoint, out_v[kOutVRef]},
                  {S::drive_depth_setpoint, out_v[kOutZRef]},
                  {S::drive_payload_mass, out_v[kOutMpl]}},
                 &f);
  } else {
    const NodeStats s = stats();
    const int page = stats_page_;
    stats_page_ = (stats_page_ + 1) % stats_pages_;
    using S = msg::HIL_PlantStats;
    std::vector<std::pair<int, double>> v{{S::stats_page, page}};
    switch (page) {
      case 0:
        v.push_back({S::stats_plant_time, time()});
        v.push_back({S::stats_faults_active, static_cast<double>(plant_->active_faults())});
        break;
      case 1:
        v.push_back({S::stats_ticks, static_cast<double>(s.ticks)});
        v.push_back({S::stats_overruns, static_cast<double>(s.overruns)});
        break;
      case 2: {
        const LatencySummary w = summarize(window_work_);
        window_work_.clear();
        stats_.window_work = w;
        v.push_back({S::stats_work_p50, std::round(w.p50_us)});
        v.push_back({S::stats_work_p99, std::round(w.p99_us)});
        v.push_back({S::stats_work_max, std::round(w.max_us)});
        break;
      }
      case 3: {
        const LatencySummary w = summarize(window_late_);
        window_late_.clear();
        stats_.window_late = w;
        v.push_back({S::stats_late_p50, std::round(w.p50_us)});
        v.push_back({S::stats_late_p99, std::round(w.p99_us)});
        v.push_back({S::stats_late_max, std::round(w.max_us)});
        break;
      }
      case 4:
        v.push_back({S::stats_frames_sent, static_cast<double>(s.frames_sent)});
        v.push_back({S::stats_send_errors, static_cast<double>(s.send_errors)});
        break;
      case 5:
        v.push_back({S::stats_rx_frames, static_cast<double>(s.rx_frames)});
        v.push_back({S::stats_rx_ignored, static_cast<double>(s.rx_ignored())});
        break;
      default:  // 6: what HIL_Command frames came to (16-bit fields saturate)
        v.push_back({S::stats_cmd_accepted, static_cast<double>(s.commands.accepted)});
        v.push_back({S::stats_cmd_not_allowed, static_cast<double>(s.commands.not_allowed)});
        v.push_back({S::stats_cmd_refused,
                     static_cast<double>(s.commands.out_of_range + s.commands.rejected)});
        break;
    }
    pack_signals(tx.message, v, &f);
  }
  out->push_back(f);
}

const std::vector<CanFrame>& HilNode::tick() {
  // Delayed clears due by the start of this tick.
  for (auto it = pending_clears_.begin(); it != pending_clears_.end();) {
    if (it->first <= time() + 1e-12) {
      plant_->clear(it->second);
      event(false, strf("fault %s cleared", wp::fault_name(it->second)));
      it = pending_clears_.erase(it);
    } else {
      ++it;
    }
  }
  const double mass_before = plant_->payload_mass();
  plant_->step(1);
  ++stats_.ticks;
  // A payload picked up or set down is reported at once, not only at the next cycle: the
  // diagnosis's payload residuals use the mass the drive reports.
  const bool mass_changed = plant_->payload_mass() != mass_before;
  if (state_ == DriveState::init) state_ = DriveState::running;
  if (state_ == DriveState::stopping && time() >= stop_end_ - 1e-12) {
    state_ = DriveState::stopped;
    event(false, "drive stopped (standstill)");
  }
  due_.clear();
  const long k = plant_->ticks();
  for (const TxMessage& tx : tx_) {
    if (k % tx.period == 0 || (mass_changed && tx.kind == TxMessage::status)) emit(tx, &due_);
  }
  return due_;
}

void HilNode::record_timing(double work_s, double late_s, bool overrun) {
  const double work_us = 1e6 * work_s;
  const double late_us = 1e6 * std::max(0.0, late_s);
  work_hist_.add(work_us);
  late_hist_.add(late_us);
  // The window holds at most one reporting cycle of ticks (the stats pages clear it).
  if (window_work_.size() < 1'000'000) window_work_.push_back(static_cast<float>(work_us));
  if (window_late_.size() < 1'000'000) window_late_.push_back(static_cast<float>(late_us));
  if (overrun) ++stats_.overruns;
}

void HilNode::record_send(const CanFrame& frame, bool ok) {
  if (!ok) {
    ++stats_.send_errors;
    return;
  }
  ++stats_.frames_sent;
  if (frame.message >= 0 && static_cast<std::size_t>(frame.message) < wc::kMessageCount) {
    ++stats_.sent_per_message[static_cast<std::size_t>(frame.message)];
  }
}

NodeStats HilNode::stats() const {
  NodeStats s = stats_;
  s.work = {work_hist_.quantile(0.5), work_hist_.quantile(0.99), work_hist_.max(),
            work_hist_.count()};
  s.late = {late_hist_.quantile(0.5), late_hist_.quantile(0.99), late_hist_.max(),
            late_hist_.count()};
  return s;
}

std::string HilNode::summary() const {
  const NodeStats s = stats();
  std::string out = strf("plant time %.3f s, %ld ticks, %ld overruns, drive %s%s\n", time(),
                         s.ticks, s.overruns, drive_state_name(state_),
                         alarm_stop_ ? " (alarm stop)" : "");
  out += strf("tick work [us]: p50 %.0f  p99 %.0f  max %.0f;  wake-up lateness [us]: p50 %.0f  "
              "p99 %.0f  max %.0f\n",
              s.work.p50_us, s.work.p99_us, s.work.max_us, s.late.p50_us, s.late.p99_us,
              s.late.max_us);
  out += strf("frames sent: %llu, send errors: %llu\n",
              static_cast<unsigned long long>(s.frames_sent),
              static_cast<unsigned long long>(s.send_errors));
  for (const auto& [idx, period] : schedule_) {
    const wc::MessageCodec& m = wc::kMessages[idx];
    out += strf("  0x%03X %-22s %llu (every %ld ticks)\n", m.frame_id, m.name,
                static_cast<unsigned long long>(s.sent_per_message[static_cast<std::size_t>(idx)]),
                period);
  }
  out += strf("frames received: %llu, ignored: %llu", static_cast<unsigned long long>(s.rx_frames),
              static_cast<unsigned long long>(s.rx_ignored()));
  std::string parts;
  for (std::size_t r = 0; r < s.rx_by_result.size(); ++r) {
    if (s.rx_by_result[r] == 0) continue;
    parts += strf("%s%s %llu", parts.empty() ? "" : ", ", rx_result_name(static_cast<RxResult>(r)),
                  static_cast<unsigned long long>(s.rx_by_result[r]));
  }
  if (!parts.empty()) out += " (" + parts + ")";
  if (s.rx_dropped > 0) {
    out += strf(", dropped before reading: %llu", static_cast<unsigned long long>(s.rx_dropped));
  }
  out += "\n";
  const CommandStats& c = s.commands;
  auto u = [](std::uint64_t n) { return static_cast<unsigned long long>(n); };
  out += strf("commands %s: received %llu, accepted %llu, not allowed %llu, out of range %llu, "
              "beyond the plant's limits %llu, duplicate %llu\n",
              config_.options.allow_commands ? "allowed" : "not allowed", u(c.received),
              u(c.accepted), u(c.not_allowed), u(c.out_of_range), u(c.rejected), u(c.duplicate));
  return out;
}

void HilNode::note_first(RxResult r, std::uint32_t id, std::size_t len) {
  const auto i = static_cast<std::size_t>(r);
  if (r == RxResult::accepted || r == RxResult::not_for_plant || warned_[i]) return;
  warned_[i] = true;
  if (r == RxResult::command_not_allowed) {
    event(true, strf("%s ignored: commands are not allowed (start the plant with "
                     "--allow-commands; further ones are counted silently)",
                     msg::HIL_Command::name));
    return;
  }
  event(true, strf("frame 0x%X [%zu] ignored: %s (further such frames are counted silently)",
                   static_cast<unsigned>(id), len, rx_result_name(r)));
}

RxResult HilNode::handle_frame(std::uint32_t id, bool is_extended, const std::uint8_t* data,
                               std::size_t len) {
  ++stats_.rx_frames;
  RxResult r = RxResult::unknown_id;
  const wc::MessageCodec* m = wc::find_message(id, is_extended);
  if (m != nullptr) {
    const auto idx = static_cast<int>(m - wc::kMessages);
    ++stats_.rx_per_message[static_cast<std::size_t>(idx)];
    double v[32] = {0.0};
    if (idx != command_message_ && idx != fault_message_ && idx != alarm_message_) {
      r = len == m->length ? RxResult::not_for_plant : RxResult::wrong_length;
    } else if (len != m->length || data == nullptr || m->unpack(data, len, v) != 0) {
      r = RxResult::wrong_length;
    } else if (idx == command_message_) {
      r = on_command(v);
    } else {
      r = RxResult::accepted;
      for (std::size_t k = 0; k < m->signal_count; ++k) {
        if (!in_range(m->signals[k], v[k])) r = RxResult::out_of_range;
      }
      if (r == RxResult::accepted) {
        if (idx == fault_message_) r = on_fault_inject(v);
        else r = on_alarm(v);
      }
    }
  }
  ++stats_.rx_by_result[static_cast<std::size_t>(r)];
  if (r != RxResult::not_allowed) note_first(r, id, len);
  return r;
}

void HilNode::begin_stop(double decel) {
  const double t = time();
  const wp::Profile& p = plant_->profile();
  const double h = 1e-4;
  const wp::Reference now = p.at(t);
  // Reference acceleration now (central difference; forward at the profile's start).
  const double a0 = t - h >= p.t_start() ? (p.at(t + h).v - p.at(t - h).v) / (2.0 * h)
                                         : (p.at(t + h).v - now.v) / h;
  wp::ProfileSpec spec = config_.profile;
  spec.kind = wp::ProfileKind::stop;
  spec.stop_v0 = now.v;
  spec.stop_a0 = std::isfinite(a0) ? a0 : 0.0;
  spec.stop_decel = decel;
  plant_->set_profile(spec);
  stop_end_ = t + plant_->profile().stop_time();
}

RxResult HilNode::on_command(const double* v) {
  CommandStats& cs = stats_.commands;
  ++cs.received;
  const RxResult r = check_command(v);
  switch (r) {
    case RxResult::accepted: ++cs.accepted; break;
    case RxResult::command_not_allowed: ++cs.not_allowed; break;
    case RxResult::out_of_range: ++cs.out_of_range; break;
    case RxResult::rejected: ++cs.rejected; break;
    case RxResult::duplicate: ++cs.duplicate; break;
    default: break;
  }
  return r;
}

RxResult HilNode::check_command(const double* v) {
  using C = msg::HIL_Command;
  // The DBC's ranges and VAL_ tables first (as for HIL_FaultInject), then the gate.
  const wc::MessageCodec& m = wc::kMessages[C::index];
  for (std::size_t k = 0; k < m.signal_count; ++k) {
    if (!in_range(m.signals[k], v[k])) return RxResult::out_of_range;
  }
  if (!wc::from_value<val::CmdRun>(static_cast<int>(v[C::cmd_run])) ||
      !wc::from_value<val::CmdProfile>(static_cast<int>(v[C::cmd_profile]))) {
    return RxResult::out_of_range;
  }
  if (!config_.options.allow_commands) return RxResult::command_not_allowed;
  const int counter = static_cast<int>(v[C::cmd_counter]);
  if (counter == last_cmd_counter_) return RxResult::duplicate;
  last_cmd_counter_ = counter;
  const auto run = static_cast<val::CmdRun>(static_cast<int>(v[C::cmd_run]));
  const int kind = static_cast<int>(v[C::cmd_profile]);
  const double speed = v[C::cmd_speed_setpoint];
  const double depth = v[C::cmd_depth_setpoint];
  const double mass = v[C::cmd_payload_mass];
  if (run == val::CmdRun::run) {
    wp::ProfileSpec spec = config_.profile;
    spec.kind = static_cast<wp::ProfileKind>(kind);
    if (spec.kind == wp::ProfileKind::constant_speed) spec.speed = speed;
    if (spec.kind == wp::ProfileKind::goto_depth) {
      spec.target_depth = depth;
      if (std::fabs(speed) > 0.0) spec.speed = std::fabs(speed);
    }
    if (spec.kind == wp::ProfileKind::payload_change) {
      if (mass > 0.0) spec.new_payload_mass = mass;
      else spec.kind = wp::ProfileKind::hold;  // 0 keeps the current mass
    }
    // The plant's limits (CommandLimits): refused, never clamped into something else.
    std::string beyond;
    const CommandLimits& lim = limits_;
    const bool uses_speed = spec.kind == wp::ProfileKind::constant_speed ||
                            spec.kind == wp::ProfileKind::goto_depth;
    if (uses_speed && std::fabs(speed) > lim.max_speed) {
      beyond = strf("speed %.3f m/s beyond the drive's %.3f m/s", speed, lim.max_speed);
    } else if (spec.kind == wp::ProfileKind::goto_depth &&
               (depth < lim.min_depth || depth > lim.max_depth)) {
      beyond = strf("depth %.2f m outside the end stops %.2f .. %.2f m", depth, lim.min_depth,
                    lim.max_depth);
    } else if (spec.kind == wp::ProfileKind::payload_change && mass > lim.max_payload_mass) {
      beyond = strf("payload %.2f kg beyond the %.2f kg the drive holds", mass,
                    lim.max_payload_mass);
    }
    if (!beyond.empty()) {
      event(true, strf("%s run %s rejected: %s", C::name,
                       wp::profile_name(static_cast<wp::ProfileKind>(kind)), beyond.c_str()));
      return RxResult::rejected;
    }
    try {
      plant_->set_profile(spec);
    } catch (const std::invalid_argument& e) {
      event(true, strf("%s run %s rejected: %s", C::name,
                       wp::profile_name(static_cast<wp::ProfileKind>(kind)), e.what()));
      return RxResult::rejected;
    }
    reported_profile_ = kind;
    state_ = DriveState::running;
    alarm_stop_ = false;
    event(false, strf("%s: run %s (speed %.3f m/s, depth %.2f m, mass %.2f kg)", C::name,
                      wp::profile_name(static_cast<wp::ProfileKind>(kind)), speed, depth, mass));
    return RxResult::accepted;
  }
  const bool quick = run == val::CmdRun::quick_stop;
  if (state_ == DriveState::running || state_ == DriveState::init ||
      (quick && (state_ == DriveState::stopping ||
                 (state_ == DriveState::fault_stop && time() < stop_end_)))) {
    begin_stop(quick ? config_.options.quick_stop_decel : config_.options.stop_decel);
    if (state_ != DriveState::fault_stop) state_ = DriveState::stopping;
    event(false, strf("%s: %s, standstill in %.2f s", C::name,
                      quick ? "quick stop" : wc::label(val::CmdRun::stop),
                      plant_->profile().stop_time()));
  }
  return RxResult::accepted;
}

RxResult HilNode::on_fault_inject(const double* v) {
  using F = msg::HIL_FaultInject;
  if (!config_.options.allow_fault_injection) {
    event(true, strf("%s ignored: fault injection is not allowed (start the plant with "
                     "--allow-fault-injection)", F::name));
    return RxResult::not_allowed;
  }
  // In range (handle_frame checked the DBC ranges), so these are the DBC's table values.
  const std::optional<wp::Fault> fault = wp::fault_from_number(static_cast<int>(v[F::fi_fault]));
  const std::optional<wp::FaultMode> mode =
      wc::from_value<wp::FaultMode>(static_cast<int>(v[F::fi_mode]));
  const std::optional<wp::FaultShape> shape =
      wc::from_value<wp::FaultShape>(static_cast<int>(v[F::fi_shape]));
  if (!fault || !mode || !shape) return RxResult::out_of_range;
  const char* name = wp::fault_name(*fault);
  const double value = v[F::fi_value];
  const double delay = v[F::fi_onset_delay];
  const double ramp = v[F::fi_ramp_time];
  const double t = time();
  if (*mode == wp::FaultMode::clear) {
    if (delay <= 0.0) {
      plant_->clear(*fault);
      event(false, strf("%s: fault %s cleared", F::name, name));
    } else {
      pending_clears_.emplace_back(t + delay, *fault);
      event(false, strf("%s: fault %s to be cleared at %.3f s", F::name, name, t + delay));
    }
    return RxResult::accepted;
  }
  wp::FaultSpec spec;
  spec.fault = *fault;
  spec.mode = *mode;
  spec.shape = *shape;
  spec.value = value;
  spec.onset = t + delay;
  spec.ramp_time = ramp;
  try {
    plant_->inject(spec);
  } catch (const std::invalid_argument& e) {
    event(true, strf("%s %s %s %g rejected: %s", F::name, name, wc::label(*mode), value, e.what()));
    return RxResult::rejected;
  }
  // A parameter may not be checked by inject() (sensor faults): nothing else can fail here.
  for (auto it = pending_clears_.begin(); it != pending_clears_.end();) {
    it = it->second == *fault ? pending_clears_.erase(it) : it + 1;
  }
  const bool is_ramp = *shape == wp::FaultShape::ramp;
  event(false, strf("%s: %s (%s) %s %g, %s%s, onset %.3f s", F::name, name,
                    wp::fault_info(*fault).target, wc::label(*mode), value, wc::label(*shape),
                    is_ramp ? strf(" %.1f s", ramp).c_str() : "", spec.onset));
  return RxResult::accepted;
}

RxResult HilNode::on_alarm(const double* v) {
  using A = msg::GW_Alarm;
  const std::array<double, 5> now{v[A::alarm_latched], v[A::alarm_acknowledged],
                                  v[A::alarm_severity], v[A::alarm_isolation],
                                  v[A::alarm_candidates]};
  if (!have_alarm_ || now != last_alarm_) {
    std::string candidates;
    const auto mask = static_cast<unsigned>(now[4]);
    for (const wp::FaultInfo& info : wp::kFaultTable) {
      if (mask >> wp::fault_index(info.fault) & 1u) {
        candidates += strf("%s%s", candidates.empty() ? "" : ",", wp::fault_name(info.fault));
      }
    }
    const char* severity = wc::label(static_cast<val::AlarmSeverity>(static_cast<int>(now[2])));
    const char* isolation = wc::label(static_cast<val::AlarmIsolation>(static_cast<int>(now[3])));
    event(now[0] > 0.5 && now[1] < 0.5,
          strf("%s: %s%s, severity %s, %s, candidates %s", A::name,
               now[0] > 0.5 ? "latched" : "not latched", now[1] > 0.5 ? " (acknowledged)" : "",
               severity != nullptr ? severity : "?", isolation != nullptr ? isolation : "?",
               candidates.empty() ? "-" : candidates.c_str()));
    last_alarm_ = now;
    have_alarm_ = true;
  }
  if (config_.options.stop_on_alarm && now[0] > 0.5 && now[1] < 0.5 &&
      state_ != DriveState::fault_stop) {
    begin_stop(config_.options.stop_decel);
    state_ = DriveState::fault_stop;
    alarm_stop_ = true;
    event(true, strf("alarm stop: controlled stop, standstill in %.2f s",
                     plant_->profile().stop_time()));
  }
  return RxResult::accepted;
}

CanFrame HilNode::fault_inject_frame(const wp::FaultSpec& spec, double delay) {
  using F = msg::HIL_FaultInject;
  const wc::MessageCodec& m = wc::kMessages[F::index];
  double phys[32] = {0.0};
  auto set = [&](int k, double value) { phys[k] = clamp_to(m.signals[k], value); };
  set(F::fi_fault, static_cast<double>(static_cast<int>(spec.fault)));
  set(F::fi_mode, static_cast<double>(static_cast<int>(spec.mode)));
  set(F::fi_shape, static_cast<double>(static_cast<int>(spec.shape)));
  set(F::fi_value, spec.value);
  set(F::fi_onset_delay, delay);
  set(F::fi_ramp_time, spec.ramp_time);
  CanFrame f;
  const int rc = m.pack(phys, f.data.data(), f.data.size());
  if (rc < 0) throw std::logic_error(std::string("pack of ") + F::name + " failed");
  f.id = m.frame_id;
  f.is_extended = m.is_extended;
  f.len = static_cast<std::uint8_t>(rc);
  f.message = static_cast<int>(F::index);
  return f;
}

void HilNode::run_unpaced(long n_ticks, bool with_fault_frames, std::vector<TimedFrame>* out) {
  using clock = std::chrono::steady_clock;
  const auto& faults = config_.faults;
  auto fault_frames_due = [&](double t) {
    while (with_fault_frames && scenario_frames_done_ < faults.size() &&
           faults[scenario_frames_done_].onset <= t + 1e-9) {
      out->push_back({t, fault_inject_frame(faults[scenario_frames_done_], 0.0)});
      ++scenario_frames_done_;
    }
  };
  if (plant_->ticks() == 0) fault_frames_due(0.0);
  for (long k = 0; k < n_ticks; ++k) {
    const auto t0 = clock::now();
    const std::vector<CanFrame>& frames = tick();
    const double work = std::chrono::duration<double>(clock::now() - t0).count();
    record_timing(work, 0.0, false);
    const double t = time();
    fault_frames_due(t);
    for (const CanFrame& f : frames) {
      out->push_back({t, f});
      record_send(f, true);
    }
  }
}

}  // namespace pywinch::sim
