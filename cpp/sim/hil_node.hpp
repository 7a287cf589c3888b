// The virtual winch as a CAN node, independent of the transport: what `winch-plant`
// (SocketCAN, cpp/app) and `pywinch plant` / `pywinch simulate` (python-can, through the
// pybind11 module) have in common, so that both hosts put the same frames on the bus and act
// the same way on what they receive.
//
// HilNode owns a WinchPlant and plays the DBC nodes Drive, DrumEncoder, BearingSensor1,
// BearingSensor2, DepthSensor and the statistics part of HIL (docs/bus.md):
//
//   tick()          steps the plant one tick and returns the frames due at the new tick,
//                   lowest identifier first: every cyclic message those nodes send, at its
//                   GenMsgCycleTime (taken from the DBC at build time through the codec
//                   table), plus HIL_PlantStats (one multiplexer page per frame, pages in
//                   turn). Every frame is packed by the generated codec; values are clamped
//                   to the DBC range first. Rolling counters: Drive_Currents, Drive_Voltages
//                   and Drive_RotorEncoder carry one shared drive sample counter per tick;
//                   every other message has its own counter, +1 per frame, modulo the
//                   counter signal's range + 1.
//   handle_frame()  acts on HIL_Command (only when commands are allowed: run / stop / quick
//                   stop, profile and set-points; a repeated cmd_counter is a duplicate and
//                   ignored; a set-point outside the DBC range is out_of_range, one beyond
//                   the plant's limits — command_limits() — is rejected), HIL_FaultInject (only
//                   when fault injection is allowed; onset = plant time at receipt + delay),
//                   GW_Alarm (logged with plant time when its content changes; with
//                   stop_on_alarm a latched, unacknowledged alarm brings the winch to a
//                   controlled stop: drive_state fault_stop, drive_alarm_stop 1). Everything
//                   else is counted and ignored; nothing a frame contains can make it throw.
//
// Drive state machine (DBC VAL_ of drive_state): init until the first tick, then running
// (following a profile), stopping (ramping to standstill after stop / quick stop), stopped
// (holding at standstill), fault_stop (stopped by a gateway alarm; a run command resets it).
//
// The host measures the timing of each tick (work time, wake-up lateness, overrun) and
// reports whether each frame could be sent; the node keeps the statistics (whole run and
// per reporting window) that go into HIL_PlantStats and the exit summary.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "can/contract.hpp"
#include "plant/faults.hpp"
#include "plant/params.hpp"
#include "plant/profile.hpp"
#include "sim/winch_model.hpp"

namespace pywinch::sim {

/// A CAN frame as the node produces or consumes it (classical or FD payload).
struct CanFrame {
  std::uint32_t id = 0;
  bool is_extended = false;
  std::uint8_t len = 0;                 ///< data length in bytes
  std::array<std::uint8_t, 64> data{};  ///< the plant's own frames use at most 8
  int message = -1;                     ///< index into can::kMessages, -1 if not in the DBC
};

/// A frame with the plant time at which it is sent.
struct TimedFrame {
  double time;
  CanFrame frame;
};

/// The drive state machine: the DBC's drive_state VAL_ table (generated, can/contract.hpp).
using DriveState = can::val::DriveState;
const char* drive_state_name(DriveState s);

/// What the node did with a received frame.
enum class RxResult {
  accepted,          ///< acted on (or a valid frame that changes nothing, e.g. a stop while stopped)
  duplicate,         ///< HIL_Command with a repeated cmd_counter
  not_for_plant,     ///< a valid DBC frame the virtual winch does not consume (GW_Status, GW_Ack…)
  unknown_id,        ///< not a DBC identifier
  wrong_length,      ///< a DBC identifier with a data length other than the DBC's
  out_of_range,      ///< a signal outside its DBC range (or not a finite number)
  not_allowed,       ///< HIL_FaultInject without fault injection allowed
  rejected,          ///< in range, but the plant refused it (e.g. a parameter out of its domain,
                     ///< a set-point beyond the plant's limits)
  command_not_allowed,  ///< HIL_Command without commands allowed
};
constexpr std::size_t kRxResultCount = 9;
const char* rx_result_name(RxResult r);

struct NodeOptions {
  bool allow_fault_injection = false;
  bool allow_commands = false;    ///< act on HIL_Command (otherwise counted and ignored)
  bool stop_on_alarm = false;
  double stop_decel = 0.3;        ///< stop (cmd_run = stop, alarm stop) peak deceleration [m/s²]
  double quick_stop_decel = 1.5;  ///< quick stop peak deceleration [m/s²]
};

/// Everything a run is made of (a scenario file plus command-line options).
struct NodeConfig {
  plant::PlantParams params{};
  std::uint64_t seed = 0;
  bool noise = true;
  plant::ProfileSpec profile{};
  std::vector<plant::FaultSpec> faults;  ///< scenario faults, absolute plant-time onsets
  NodeOptions options{};
};

/// Sets one [profile] key of a scenario ("stroke", "speed", …; not "kind"); throws
/// std::invalid_argument naming an unknown key.
using plant::set_profile_key;  // cpp/plant/profile.hpp

/// Latency statistics in microseconds: a histogram of 1 µs bins up to 65,535 µs (the
/// range of the DBC's 16-bit µs fields), 1 ms bins up to 10 s, one overflow bin; max exact.
class LatencyHistogram {
 public:
  LatencyHistogram();
  void add(double us);
  long count() const { return count_; }
  /// Quantile q in 0..1 (bin resolution, 1 µs); 0 when empty.
  double quantile(double q) const;
  double max() const { return max_; }

 private:
  std::vector<std::uint32_t> bins_;
  long count_ = 0;
  double max_ = 0.0;
};

struct LatencySummary {
  double p50_us = 0.0, p99_us = 0.0, max_us = 0.0;
  long count = 0;
};

/// An event worth telling the operator (alarm received, command acted on, frame ignored).
struct NodeEvent {
  double time;  ///< plant time [s]
  bool warning;
  std::string text;
};

/// What HIL_Command frames came to (each frame counts once, also in rx_by_result).
struct CommandStats {
  std::uint64_t received = 0;      ///< HIL_Command frames of the DBC's length
  std::uint64_t accepted = 0;      ///< acted on
  std::uint64_t not_allowed = 0;   ///< commands not allowed (no --allow-commands)
  std::uint64_t out_of_range = 0;  ///< a value outside its DBC range or VAL_ table
  std::uint64_t rejected = 0;      ///< in the DBC range, beyond the plant's limits
  std::uint64_t duplicate = 0;     ///< repeated cmd_counter
};

/// The plant's limits a HIL_Command set-point is checked against (from the parameters and
/// the scenario's profile): the depth range between the end stops (the wire paid out at
/// max_depth), the payload speed at which the back-EMF reaches the drive's voltage limit
/// (no load), and the payload mass the drive's torque limit holds at standstill.
struct CommandLimits {
  double min_depth = 0.0, max_depth = 0.0;  ///< [m]
  double max_speed = 0.0;                   ///< [m/s], either direction
  double max_payload_mass = 0.0;            ///< [kg]
};

struct NodeStats {
  long ticks = 0;
  long overruns = 0;
  LatencySummary work, late;     ///< whole run
  LatencySummary window_work, window_late;  ///< last reporting window (HIL_PlantStats)
  std::uint64_t frames_sent = 0;
  std::uint64_t send_errors = 0;  ///< frames not sent after the retries within their tick
  std::vector<std::uint64_t> sent_per_message;  ///< by can::kMessages index
  std::uint64_t rx_frames = 0;
  std::array<std::uint64_t, kRxResultCount> rx_by_result{};  ///< by RxResult
  std::vector<std::uint64_t> rx_per_message;    ///< by can::kMessages index
  std::uint64_t rx_dropped = 0;  ///< frames the host lost before the node saw them
  CommandStats commands;
  /// Frames ignored in the DBC's sense: unknown id, wrong length, out of range, not allowed
  /// (fault injection or commands), rejected.
  std::uint64_t rx_ignored() const;
};

class HilNode {
 public:
  explicit HilNode(const NodeConfig& config);
  ~HilNode();
  HilNode(const HilNode&) = delete;
  HilNode& operator=(const HilNode&) = delete;

  /// Advances the plant one tick; returns the frames due at the new tick, lowest id first
  /// (valid until the next call).
  const std::vector<CanFrame>& tick();
  /// Acts on a received frame (see the header comment); never throws for frame content.
  RxResult handle_frame(std::uint32_t id, bool is_extended, const std::uint8_t* data,
                        std::size_t len);
  /// The host's timing of the tick just done: work time, wake-up lateness [s], overrun.
  void record_timing(double work_s, double late_s, bool overrun);
  /// The host's outcome of sending one frame that tick() returned.
  void record_send(const CanFrame& frame, bool ok);
  /// Frames the host knows it lost (e.g. a socket receive-queue overflow).
  void record_rx_dropped(std::uint64_t n) { stats_.rx_dropped += n; }

  /// Steps n ticks as fast as possible (no pacing), measuring each tick's work time; appends
  /// every frame with its plant time, and, when with_fault_frames, the HIL_FaultInject frame
  /// of each scenario fault at its onset (ahead of that tick's sensor frames).
  void run_unpaced(long n_ticks, bool with_fault_frames, std::vector<TimedFrame>* out);

  /// Events since the last call.
  std::vector<NodeEvent> take_events();
  /// Statistics now.
  NodeStats stats() const;
  /// A multi-line human-readable summary of stats() (the exit report of both hosts).
  std::string summary() const;

  DriveState state() const { return state_; }
  bool alarm_stop() const { return alarm_stop_; }
  double time() const { return plant_->time(); }
  const WinchPlant& plant() const { return *plant_; }
  const NodeConfig& config() const { return config_; }
  /// The limits HIL_Command set-points are checked against.
  const CommandLimits& command_limits() const { return limits_; }
  /// The DBC messages this node sends, by can::kMessages index, and their period in ticks.
  const std::vector<std::pair<int, long>>& schedule() const { return schedule_; }

  /// The HIL_FaultInject frame that injects spec `delay` seconds after its receipt (values
  /// clamped to the DBC ranges: onset delay and ramp time 0..409.5 s, 0.1 s resolution).
  static CanFrame fault_inject_frame(const plant::FaultSpec& spec, double delay);

 private:
  struct TxMessage;
  void build_tx_table();
  void emit(const TxMessage& tx, std::vector<CanFrame>* out);
  /// Packs (signal index, physical value) pairs, the other signals 0, values clamped to range.
  void pack_signals(int message, const std::vector<std::pair<int, double>>& values,
                    CanFrame* frame) const;
  RxResult on_command(const double* v);
  RxResult check_command(const double* v);
  RxResult on_fault_inject(const double* v);
  RxResult on_alarm(const double* v);
  void begin_stop(double decel);
  void event(bool warning, std::string text);
  void note_first(RxResult r, std::uint32_t id, std::size_t len);

  NodeConfig config_;
  std::unique_ptr<WinchPlant> plant_;
  std::vector<TxMessage> tx_;
  long status_sent_ = 0;  // Drive_Status frames sent (its rolling counter)
  std::vector<std::pair<int, long>> schedule_;
  std::vector<CanFrame> due_;
  std::vector<std::uint64_t> counters_;  // per counter group
  int stats_message_ = -1, status_message_ = -1;
  int command_message_ = -1, fault_message_ = -1, alarm_message_ = -1;
  int stats_page_ = 0, stats_pages_ = 1;

  DriveState state_ = DriveState::init;
  bool alarm_stop_ = false;
  int reported_profile_ = 0;
  double stop_end_ = 0.0;
  int last_cmd_counter_ = -1;
  std::vector<std::pair<double, plant::Fault>> pending_clears_;  // (plant time, fault)
  std::size_t scenario_frames_done_ = 0;
  std::array<double, 5> last_alarm_{};  // latched, acknowledged, severity, isolation, candidates
  bool have_alarm_ = false;
  std::array<bool, kRxResultCount> warned_{};
  CommandLimits limits_;

  NodeStats stats_;
  LatencyHistogram work_hist_, late_hist_;
  std::vector<float> window_work_, window_late_;
  std::vector<NodeEvent> events_;
};

}  // namespace pywinch::sim
