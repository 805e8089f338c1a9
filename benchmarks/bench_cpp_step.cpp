// Timing driver of the exported C++ detector (benchmarks/bench_cpp.py compiles and runs it).
//
//   g++ -O2 -std=c++17 -I EXPORT_DIR benchmarks/bench_cpp_step.cpp -o bench_cpp_step
//   ./bench_cpp_step LOG.csv WARMUP REPEATS
//
// Reads LOG.csv with detect_csv's reader (all samples in memory first), then
//   * per step: after WARMUP steps, every later Detector::step_bits() is timed alone with
//     std::chrono::steady_clock (its own cost is measured too: two back-to-back now());
//   * batch: the whole log REPEATS times, one clock pair around each pass (no per-step
//     clock), reset() between passes; the fastest and the median pass per step.
// Prints one JSON object (nanoseconds). The flag bits are summed into a checksum so
// that no step can be optimised away; every pass must give the same checksum.

#define JAXSLIP_DETECT_CSV_NO_MAIN
#include <algorithm>
#include <chrono>

#include "detect_csv.cpp"

using Clock = std::chrono::steady_clock;

static double ns(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::nano>(b - a).count();
}

static double percentile(std::vector<double> v, double p) {  // numpy's linear method
  std::sort(v.begin(), v.end());
  const double x = p / 100.0 * static_cast<double>(v.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(x);
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (x - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: bench_cpp_step LOG.csv WARMUP REPEATS\n");
    return 2;
  }
  std::vector<jaxslip::Sample> samples;
  bool feet = true, contact = true;
  try {
    jaxslip_csv::CsvLog log(argv[1]);
    jaxslip::Sample s;
    while (log.next(s)) samples.push_back(s);
    feet = log.feet_given();
    contact = log.contact_given();
  } catch (const jaxslip_csv::LogError& e) {
    std::fprintf(stderr, "%s\n", e.message.c_str());
    return 2;
  }
  const std::size_t warmup = std::strtoul(argv[2], nullptr, 10);
  const int repeats = std::atoi(argv[3]);
  if (warmup >= samples.size() || repeats < 1) return 2;

  jaxslip::Detector d;
  std::vector<double> step_ns;
  step_ns.reserve(samples.size() - warmup);
  unsigned long checksum = 0;
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const Clock::time_point a = Clock::now();
    const std::uint8_t bits = d.step_bits(samples[k]);
    const Clock::time_point b = Clock::now();
    checksum += bits;
    if (k >= warmup) step_ns.push_back(ns(a, b));
  }
  std::vector<double> clock_ns(step_ns.size());
  for (double& c : clock_ns) {
    const Clock::time_point a = Clock::now();
    const Clock::time_point b = Clock::now();
    c = ns(a, b);
  }
  std::vector<double> pass_ns;
  for (int r = 0; r < repeats; ++r) {
    d.reset();
    unsigned long sum = 0;
    const Clock::time_point a = Clock::now();
    for (const jaxslip::Sample& s : samples) sum += d.step_bits(s);
    const Clock::time_point b = Clock::now();
    if (sum != checksum) {
      std::fprintf(stderr, "checksum differs between passes\n");
      return 1;
    }
    pass_ns.push_back(ns(a, b) / static_cast<double>(samples.size()));
  }
  double mean = 0.0;
  for (double v : step_ns) mean += v;
  mean /= static_cast<double>(step_ns.size());
  std::printf(
      "{\"detector\": \"%s\", \"level\": \"%s\", \"contact\": \"%s\", \"samples\": %zu, "
      "\"timed_steps\": %zu, \"step_p50_ns\": %.1f, \"step_p99_ns\": %.1f, "
      "\"step_mean_ns\": %.1f, \"step_max_ns\": %.1f, \"clock_pair_p50_ns\": %.1f, "
      "\"batch_best_ns\": %.1f, \"batch_median_ns\": %.1f, \"checksum\": %lu}\n",
      jaxslip::kDetectorName, feet ? "foot" : "joint", contact ? "given" : "torques",
      samples.size(), step_ns.size(), percentile(step_ns, 50), percentile(step_ns, 99), mean,
      *std::max_element(step_ns.begin(), step_ns.end()), percentile(clock_ns, 50),
      *std::min_element(pass_ns.begin(), pass_ns.end()), percentile(pass_ns, 50), checksum);
  return 0;
}
