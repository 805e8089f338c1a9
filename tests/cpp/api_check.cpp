// The exported header's API, checked by tests/test_export_cpp.py; then detect_csv:
//
//   api_check LOG.csv FLAGS.csv [--signals]
//
// reads the log with detect_csv's reader and checks, for the exported Detector and for a
// ThesisDetector and an EstimatorDetector built from literal parameters, that
//   * step() allocates nothing (global operator new is counted);
//   * reset() starts the stream again: the same flags a second time;
//   * step() equals slip_flags(step_bits());
//   * a sample whose t does not increase gives kTimeNotIncreasing (step(): throws) and
//     leaves the state as it was: the flags that follow equal an uninterrupted run;
// prints "api ok" (or what failed: exit 1), then runs detect_csv's command line on the
// same arguments (a malformed log skips the checks and gets detect_csv's error).

#define JAXSLIP_DETECT_CSV_NO_MAIN
#include "detect_csv.cpp"

#include <cstdlib>
#include <new>

static long g_allocations = 0;
void* operator new(std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

static int g_failures = 0;
static void check(bool ok, const char* what) {
  if (!ok) {
    std::printf("FAILED: %s\n", what);
    ++g_failures;
  }
}

template <class D>
static void exercise(D& d, const std::vector<jaxslip::Sample>& samples, const char* name) {
  std::vector<std::uint8_t> first(samples.size()), again(samples.size());
  d.reset();
  const long before = g_allocations;
  for (std::size_t k = 0; k < samples.size(); ++k) first[k] = d.step_bits(samples[k]);
  check(g_allocations == before, "step_bits allocates nothing");
  d.reset();
  long flagged = 0;
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const std::array<bool, 4> f = d.step(samples[k]);
    again[k] = static_cast<std::uint8_t>(f[0] | f[1] << 1 | f[2] << 2 | f[3] << 3);
    flagged += f[0] + f[1] + f[2] + f[3];
  }
  check(first == again, "reset() then step(): the same flags");
  d.reset();
  const std::size_t mid = samples.size() / 2;
  bool threw = false, bad_bits = false;
  for (std::size_t k = 0; k < samples.size(); ++k) {
    if (k == mid) {
      bad_bits = d.step_bits(samples[k - 1]) == jaxslip::kTimeNotIncreasing;  // t repeats
      try {
        d.step(samples[0]);  // t goes back
      } catch (const std::invalid_argument&) {
        threw = true;
      }
    }
    again[k] = d.step_bits(samples[k]);
  }
  check(bad_bits, "a repeated t gives kTimeNotIncreasing");
  check(threw, "step() throws std::invalid_argument where t goes back");
  check(first == again, "an ignored sample leaves the state unchanged");
  std::printf("api %s: %zu samples, %ld flags\n", name, samples.size(), flagged);
}

int main(int argc, char** argv) {
  std::vector<jaxslip::Sample> samples;
  try {
    if (argc < 2) throw jaxslip_csv::LogError{"usage"};
    jaxslip_csv::CsvLog log(argv[1]);
    jaxslip::Sample s;
    while (log.next(s)) samples.push_back(s);
  } catch (const jaxslip_csv::LogError&) {
    return jaxslip_csv::command_line(argc, argv);  // which reports the problem
  }
  jaxslip::Detector exported;
  exercise(exported, samples, jaxslip::kDetectorName);
  // Both detector classes are in every export: the other one from literal parameters, on
  // inputs the export's reader may have left at zero (the API's behaviour is the point).
  const jaxslip::ThesisParams thesis = {0.3, {0.5, 0.5, 0.6, 0.6}, 0.005, true, 0.008};
  jaxslip::ThesisDetector th(thesis, jaxslip::kRobotModel);
  exercise(th, samples, "ThesisDetector");
  jaxslip::EstimatorParams est = {};
  est.q_acc = 3.6e-05, est.r = 9e-04, est.gate = 16.0, est.restore_weight = 0.1;
  est.lowpass = true, est.lowpass_rc_s = 0.0016, est.min_duration_s = 0.0;
  for (int i = 0; i < 4; ++i) est.on_mps[i] = 0.06, est.off_mps[i] = 0.048;
  est.pvv0[0] = est.pvv0[3] = est.pvv0[5] = 0.01;
  jaxslip::EstimatorDetector es(est, jaxslip::kRobotModel);
  exercise(es, samples, "EstimatorDetector");
  if (g_failures) return 1;
  std::printf("api ok\n");
  return jaxslip_csv::command_line(argc, argv);
}
