// winch-plant: the virtual winch as a real-time SocketCAN process.
//
//   winch-plant --channel vcan0 [--scenario FILE] [--params FILE] [--fd] [--time-scale X]
//               [--duration S] [--allow-fault-injection] [--allow-commands]
//               [--stop-on-alarm] [--rt] [--report S]
//
// The node logic (what is sent when, what received frames do, statistics) is HilNode
// (cpp/sim/hil_node.hpp), shared with `pywinch plant`; this file is the host: option and
// scenario parsing, the raw socket, and the loop. Tick k is due at t0 + k·tick/time_scale on
// CLOCK_MONOTONIC and the loop sleeps to it with clock_nanosleep(TIMER_ABSTIME), so late
// ticks do not shift later ones (no drift); a tick that wakes late runs at once, and one
// whose work ends after the next tick's due time is an overrun. Each tick: read every frame
// waiting (at most kMaxRxPerTick), step the plant, send the frames due (retrying a full
// queue until the next tick is due), account.
//
// Exit status: 0 after --duration or SIGINT/SIGTERM (with the summary), 1 when the interface
// disappears or a system call fails, 2 for usage, scenario and parameter errors.
#include <errno.h>
#include <getopt.h>
#include <sched.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "can/codec_table.hpp"
#include "can/contract.hpp"
#include "can/socketcan.hpp"
#include "plant/faults.hpp"
#include "plant/params.hpp"
#include "plant/profile.hpp"
#include "plant/scenario.hpp"
#include "sim/cvode_integrator.hpp"
#include "sim/hil_node.hpp"

namespace {

namespace wc = pywinch::can;
namespace wp = pywinch::plant;
namespace ws = pywinch::sim;

constexpr int kMaxRxPerTick = 512;
constexpr int kRtPriority = 80;

volatile sig_atomic_t g_stop = 0;
extern "C" void on_signal(int) { g_stop = 1; }

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

void usage(std::FILE* out) {
  std::fprintf(
      out,
      "usage: winch-plant --channel IFACE [options]\n"
      "       winch-plant --version | --list-frames\n"
      "The virtual winch on a SocketCAN interface: sends the DBC's sensor, status and\n"
      "statistics frames at their cycle times, acts on command, fault-injection and alarm frames.\n"
      "  --channel IFACE          CAN interface (vcan0, can0, ...)\n"
      "  --scenario FILE          scenario TOML (pywinch/scenarios/*.toml): profile, params,\n"
      "                           faults, seed, noise (its duration is for `pywinch simulate`)\n"
      "  --params FILE            parameter overrides, TOML ([params] table or top-level keys)\n"
      "  --fd                     send CAN FD frames (the interface must be CAN FD capable)\n"
      "  --time-scale X           plant seconds per wall-clock second (default 1; 0.2 = a fifth\n"
      "                           of real time; 0 = as fast as possible)\n"
      "  --duration S             stop after S seconds of plant time (default: run until signalled)\n"
      "  --allow-fault-injection  act on %s frames (otherwise counted and ignored)\n"
      "  --allow-commands         act on %s frames: run, stop, set-points (otherwise counted\n"
      "                           and ignored; set-points beyond the plant's limits are refused)\n"
      "  --stop-on-alarm          a latched, unacknowledged %s brings the winch to a\n"
      "                           controlled stop (%s %s)\n"
      "  --rt                     ask for SCHED_FIFO (priority %d) and mlockall\n"
      "  --report S               print a status line every S wall-clock seconds (default 0: off)\n"
      "  --version                print the pywinch and SUNDIALS versions\n"
      "  --list-frames            print the DBC frames this plant sends (id, length, name, cycle)\n",
      wc::msg::HIL_FaultInject::name, wc::msg::HIL_Command::name, wc::msg::GW_Alarm::name, wc::sig::drive_state,
      wc::label(wc::val::DriveState::fault_stop), kRtPriority);
}

double parse_number(const char* opt, const char* text) {
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(text, &end);
  if (end == text || *end != '\0' || errno != 0 || !std::isfinite(v)) {
    throw UsageError(std::string(opt) + ": '" + text + "' is not a number");
  }
  return v;
}

// ---- the loop ---------------------------------------------------------------------------------

std::int64_t now_ns() {
  timespec ts{};
  if (::clock_gettime(CLOCK_MONOTONIC, &ts) != 0) {
    std::perror("winch-plant: clock_gettime");
    std::exit(1);
  }
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

timespec to_timespec(std::int64_t ns) {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(ns / 1'000'000'000);
  ts.tv_nsec = static_cast<long>(ns % 1'000'000'000);
  return ts;
}

// Sleeps until the absolute monotonic time t (returns early only when a signal asks to stop).
void sleep_until(std::int64_t t) {
  const timespec ts = to_timespec(t);
  for (;;) {
    const int rc = ::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
    if (rc == 0) return;
    if (rc != EINTR) {
      std::fprintf(stderr, "winch-plant: clock_nanosleep: %s\n", std::strerror(rc));
      std::exit(1);
    }
    if (g_stop) return;
  }
}

void print_events(ws::HilNode& node) {
  for (const ws::NodeEvent& e : node.take_events()) {
    std::fprintf(stderr, "winch-plant: [t=%.3f s] %s%s\n", e.time, e.warning ? "warning: " : "",
                 e.text.c_str());
  }
}

void request_rt() {
  sched_param sp{};
  sp.sched_priority = kRtPriority;
  if (::sched_setscheduler(0, SCHED_FIFO, &sp) != 0) {
    const int e = errno;
    std::fprintf(stderr,
                 "winch-plant: --rt: SCHED_FIFO priority %d refused (%s): needs root, "
                 "CAP_SYS_NICE or an rtprio limit; running with normal scheduling\n",
                 kRtPriority, std::strerror(e));
  } else {
    std::fprintf(stderr, "winch-plant: --rt: SCHED_FIFO priority %d\n", kRtPriority);
  }
  if (::mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    const int e = errno;
    std::fprintf(stderr,
                 "winch-plant: --rt: mlockall refused (%s): needs root, CAP_IPC_LOCK or a "
                 "memlock limit; memory may be paged\n", std::strerror(e));
  } else {
    std::fprintf(stderr, "winch-plant: --rt: memory locked (mlockall)\n");
  }
}

struct Options {
  std::string channel, scenario, params;
  bool fd = false, rt = false;
  double time_scale = 1.0, duration = -1.0, report = 0.0;
  ws::NodeOptions node;
};

int run(const Options& opt) {
  // Scenario and parameter files: the core's parser (cpp/plant/scenario.hpp), the one the
  // Python package uses too.
  ws::NodeConfig cfg;
  std::string scenario_name = "default (lower_hoist, no faults)";
  if (!opt.scenario.empty()) {
    const wp::Scenario sc = wp::load_scenario_file(opt.scenario);
    scenario_name = sc.name;
    cfg.params = sc.plant_params();
    cfg.seed = sc.seed;
    cfg.noise = sc.noise;
    cfg.profile = sc.profile_spec();
    cfg.faults = sc.faults;
  }
  if (!opt.params.empty()) {
    for (const auto& [name, value] : wp::load_params_file(opt.params)) {
      wp::set_param(cfg.params, name, value);
    }
  }
  try {
    wp::validate(cfg.params);
  } catch (const wp::ParamError& e) {
    throw UsageError(e.what());
  }
  cfg.options = opt.node;
  std::unique_ptr<ws::HilNode> node_ptr;
  try {
    node_ptr = std::make_unique<ws::HilNode>(cfg);
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("scenario: ") + e.what());
  }
  ws::HilNode& node = *node_ptr;

  std::unique_ptr<wc::SocketCan> sock;
  try {
    sock = std::make_unique<wc::SocketCan>(opt.channel, opt.fd);
  } catch (const wc::SocketError& e) {
    std::fprintf(stderr, "winch-plant: error: %s\n", e.what());
    return 1;
  }
  // The kernel may defer a normal thread's timer by up to its slack (50 us by default) to
  // batch wake-ups; a 1 ms tick wants it woken on time (measured: lateness p50 -50 us).
  if (::prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL) != 0) {
    std::fprintf(stderr, "winch-plant: warning: timer slack not set: %s\n", std::strerror(errno));
  }
  if (opt.rt) request_rt();

  struct sigaction sa{};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  if (::sigaction(SIGINT, &sa, nullptr) != 0 || ::sigaction(SIGTERM, &sa, nullptr) != 0) {
    std::perror("winch-plant: sigaction");
    return 1;
  }

  const double tick = cfg.params.tick;
  const bool paced = opt.time_scale > 0.0;
  const double dt_ns = paced ? 1e9 * tick / opt.time_scale : 0.0;
  const long max_ticks = opt.duration >= 0 ? std::lround(opt.duration / tick) : -1;
  std::fprintf(stderr,
               "winch-plant: %s (%s), scenario %s, tick %g ms, time scale %g%s, fault injection "
               "%s, commands %s, stop on alarm %s\n",
               opt.channel.c_str(), opt.fd ? "CAN FD frames" : "classical CAN",
               scenario_name.c_str(), 1e3 * tick, opt.time_scale,
               paced ? "" : " (as fast as possible)",
               opt.node.allow_fault_injection ? "allowed" : "off",
               opt.node.allow_commands ? "allowed" : "off", opt.node.stop_on_alarm ? "on" : "off");
  print_events(node);

  int status = 0;
  bool down_reported = false, behind_reported = false;
  std::uint32_t dropped_seen = 0;
  const std::int64_t t0 = now_ns();
  std::int64_t next_report = t0 + static_cast<std::int64_t>(opt.report * 1e9);
  wc::RxFrame rx;
  for (long k = 1; !g_stop && (max_ticks < 0 || k <= max_ticks); ++k) {
    const std::int64_t due = t0 + static_cast<std::int64_t>(std::llround(static_cast<double>(k) * dt_ns));
    const std::int64_t next_due = t0 + static_cast<std::int64_t>(std::llround(static_cast<double>(k + 1) * dt_ns));
    if (paced) sleep_until(due);
    if (g_stop) break;
    const std::int64_t wake = now_ns();
    const double late = paced ? 1e-9 * static_cast<double>(wake - due) : 0.0;
    if (paced && late > 1.0 && !behind_reported) {
      std::fprintf(stderr, "winch-plant: warning: more than 1 s behind the schedule; this "
                           "machine cannot run the plant at time scale %g (try a smaller "
                           "--time-scale)\n", opt.time_scale);
      behind_reported = true;
    }
    // Receive everything waiting.
    for (int n = 0; n < kMaxRxPerTick; ++n) {
      int err = 0;
      const wc::SocketCan::Io io = sock->receive(&rx, &err);
      if (io == wc::SocketCan::Io::again) break;
      if (io == wc::SocketCan::Io::gone) {
        std::fprintf(stderr, "winch-plant: error: %s: %s\n", opt.channel.c_str(),
                     wc::describe_io(io, err).c_str());
        status = 1;
        break;
      }
      if (io == wc::SocketCan::Io::down) {
        if (!down_reported) {
          std::fprintf(stderr, "winch-plant: warning: %s is down; frames are counted as send "
                               "errors until it is up again\n", opt.channel.c_str());
          down_reported = true;
        }
        break;
      }
      if (io == wc::SocketCan::Io::error) {
        std::fprintf(stderr, "winch-plant: error: receive on %s: %s\n", opt.channel.c_str(),
                     std::strerror(err));
        status = 1;
        break;
      }
      if (rx.is_error) continue;  // no error mask is set; never expected
      node.handle_frame(rx.id, rx.is_extended, rx.data, rx.is_remote ? 0 : rx.len);
    }
    if (status != 0) break;
    if (sock->rx_dropped() != dropped_seen) {
      node.record_rx_dropped(sock->rx_dropped() - dropped_seen);
      dropped_seen = sock->rx_dropped();
    }
    const std::vector<ws::CanFrame>& frames = node.tick();
    // Send; a full queue is retried until the next tick is due (1 ms when unpaced).
    const std::int64_t give_up = paced ? next_due : now_ns() + 1'000'000;
    for (const ws::CanFrame& f : frames) {
      for (;;) {
        int err = 0;
        const wc::SocketCan::Io io = sock->send(f.id, f.is_extended, f.data.data(), f.len, &err);
        if (io == wc::SocketCan::Io::ok) {
          node.record_send(f, true);
          if (down_reported) {
            std::fprintf(stderr, "winch-plant: %s is up again\n", opt.channel.c_str());
            down_reported = false;
          }
          break;
        }
        if (io == wc::SocketCan::Io::again && now_ns() < give_up) {
          sleep_until(std::min(give_up, now_ns() + 50'000));
          if (!g_stop) continue;
        }
        node.record_send(f, false);
        if (io == wc::SocketCan::Io::gone) {
          std::fprintf(stderr, "winch-plant: error: %s: %s\n", opt.channel.c_str(),
                       wc::describe_io(io, err).c_str());
          status = 1;
        } else if (io == wc::SocketCan::Io::down && !down_reported) {
          std::fprintf(stderr, "winch-plant: warning: %s is down; frames are counted as send "
                               "errors until it is up again\n", opt.channel.c_str());
          down_reported = true;
        } else if (io == wc::SocketCan::Io::error) {
          std::fprintf(stderr, "winch-plant: error: send on %s: %s\n", opt.channel.c_str(),
                       std::strerror(err));
          status = 1;
        }
        break;
      }
      if (status != 0) break;
    }
    const std::int64_t done = now_ns();
    node.record_timing(1e-9 * static_cast<double>(done - wake), late, paced && done > next_due);
    print_events(node);
    if (status != 0) break;
    if (opt.report > 0 && done >= next_report) {
      const ws::NodeStats s = node.stats();
      std::fprintf(stderr,
                   "winch-plant: t=%.3f s ticks=%ld overruns=%ld sent=%llu send_errors=%llu "
                   "rx=%llu ignored=%llu late_p99=%.0f us work_p99=%.0f us\n",
                   node.time(), s.ticks, s.overruns, static_cast<unsigned long long>(s.frames_sent),
                   static_cast<unsigned long long>(s.send_errors),
                   static_cast<unsigned long long>(s.rx_frames),
                   static_cast<unsigned long long>(s.rx_ignored()), s.window_late.p99_us,
                   s.window_work.p99_us);
      next_report += static_cast<std::int64_t>(opt.report * 1e9);
    }
  }
  const double wall = 1e-9 * static_cast<double>(now_ns() - t0);
  std::printf("winch-plant: %s after %.3f s wall clock\n%s",
              status != 0 ? "stopped on an error" : (g_stop ? "signalled" : "done"), wall,
              node.summary().c_str());
  std::fflush(stdout);
  return status;
}

}  // namespace

int main(int argc, char** argv) {
  enum { kChannel = 1000, kScenario, kParams, kFd, kTimeScale, kDuration, kAllowFi,
         kAllowCommands, kStopOnAlarm, kRt, kReport, kVersion, kListFrames, kHelp };
  static const option long_opts[] = {
      {"channel", required_argument, nullptr, kChannel},
      {"scenario", required_argument, nullptr, kScenario},
      {"params", required_argument, nullptr, kParams},
      {"fd", no_argument, nullptr, kFd},
      {"time-scale", required_argument, nullptr, kTimeScale},
      {"duration", required_argument, nullptr, kDuration},
      {"allow-fault-injection", no_argument, nullptr, kAllowFi},
      {"allow-commands", no_argument, nullptr, kAllowCommands},
      {"stop-on-alarm", no_argument, nullptr, kStopOnAlarm},
      {"rt", no_argument, nullptr, kRt},
      {"report", required_argument, nullptr, kReport},
      {"version", no_argument, nullptr, kVersion},
      {"list-frames", no_argument, nullptr, kListFrames},
      {"help", no_argument, nullptr, kHelp},
      {nullptr, 0, nullptr, 0}};
  Options opt;
  try {
    opterr = 0;
    int c = 0;
    while ((c = getopt_long(argc, argv, ":h", long_opts, nullptr)) != -1) {
      switch (c) {
        case kChannel: opt.channel = optarg; break;
        case kScenario: opt.scenario = optarg; break;
        case kParams: opt.params = optarg; break;
        case kFd: opt.fd = true; break;
        case kTimeScale:
          opt.time_scale = parse_number("--time-scale", optarg);
          if (opt.time_scale < 0) throw UsageError("--time-scale must be >= 0 (0: as fast as possible)");
          break;
        case kDuration:
          opt.duration = parse_number("--duration", optarg);
          if (opt.duration <= 0) throw UsageError("--duration must be > 0 s");
          break;
        case kAllowFi: opt.node.allow_fault_injection = true; break;
        case kAllowCommands: opt.node.allow_commands = true; break;
        case kStopOnAlarm: opt.node.stop_on_alarm = true; break;
        case kRt: opt.rt = true; break;
        case kReport:
          opt.report = parse_number("--report", optarg);
          if (opt.report < 0) throw UsageError("--report must be >= 0 s");
          break;
        case kVersion:
          std::printf("winch-plant %s (SUNDIALS %s)\n", PYWINCH_VERSION,
                      ws::CvodeIntegrator::sundials_version().c_str());
          return 0;
        case kListFrames: {
          const ws::HilNode node{ws::NodeConfig{}};
          for (const auto& [idx, period] : node.schedule()) {
            const wc::MessageCodec& m = wc::kMessages[idx];
            std::printf("0x%03X %u %s %d ms\n", m.frame_id, static_cast<unsigned>(m.length),
                        m.name, m.cycle_time_ms);
          }
          return 0;
        }
        case kHelp:
        case 'h': usage(stdout); return 0;
        case ':': throw UsageError(std::string("option ") + argv[optind - 1] + " needs a value");
        default: throw UsageError(std::string("unknown option '") + argv[optind - 1] + "'");
      }
    }
    if (optind < argc) throw UsageError(std::string("unexpected argument '") + argv[optind] + "'");
    if (opt.channel.empty()) throw UsageError("--channel IFACE is required (e.g. --channel vcan0)");
    return run(opt);
  } catch (const UsageError& e) {
    std::fprintf(stderr, "winch-plant: error: %s\n", e.what());
    if (argc < 2) usage(stderr);
    return 2;
  } catch (const wp::ParamError& e) {
    std::fprintf(stderr, "winch-plant: error: %s\n", e.what());
    return 2;
  } catch (const wp::ScenarioError& e) {
    std::fprintf(stderr, "winch-plant: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "winch-plant: error: %s\n", e.what());
    return 1;
  }
}
