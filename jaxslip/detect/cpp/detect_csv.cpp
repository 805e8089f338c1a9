// detect_csv.cpp -- the exported detector over a CSV robot log (jaxslip export --cpp).
//
//   g++ -O2 -std=c++17 DIR/detect_csv.cpp -o detect_csv
//   ./detect_csv LOG.csv FLAGS.csv [--signals]
//
// Reads a log in the CSV format `jaxslip detect` reads (jaxslip.logs.read_csv: one header
// row of column names, one row per sample, numbers only; LEG in LF RF LH RH, AXIS in x y z,
// JOINT in HAA HFE KFE):
//   t;
//   foot level: foot_pos_b_LEG_AXIS, foot_vel_b_LEG_AXIS (and, for the thesis detector,
//     foot_pos_des_b_LEG_AXIS, foot_vel_des_b_LEG_AXIS), or joint level: q_LEG_JOINT,
//     qd_LEG_JOINT (and, for the thesis detector, q_des_LEG_JOINT, qd_des_LEG_JOINT);
//     foot level wins where both are complete;
//   contact_LEG (0 or 1), or tau_LEG_JOINT with q, qd (contact estimated, SPEC §3, with the
//     exported contact model) and a gravity direction; optionally stance_planned_LEG (0 or
//     1), the controller's planned stance, told to the dynamic contact estimate;
//   the estimator also imu_gyro_b_AXIS [rad/s], imu_acc_b_AXIS [m/s^2] and a gravity
//     direction.
// The gravity direction, as jaxslip.logs.normalize_log finds it: gravity_b_AXIS (normalised);
// else from base_quat_w_w ... base_quat_w_z (-R^T e_z, R(quat) rotating B into W); else,
// from imu_gyro_b_AXIS and imu_acc_b_AXIS, the attitude filter of jaxslip.estimate.attitude
// (AttitudeFilter below: the same double operations in the same order); else from
// imu_acc_b_AXIS alone, jaxslip.logs.gravity_from_accelerometer's low-pass; else level
// ground. Other columns are ignored. Unlike
// jaxslip's reader, the estimator's foot-level (joint-level) input needs no desired
// columns. Writes FLAGS.csv: the header slip_LF,slip_RF,slip_LH,slip_RH and one row of 0/1
// per sample (with --signals also the contact used, ||F|| of the contact estimate [N] (the
// dynamic estimate: its flag gate's normal force, 0 where the foot is high), the
// detector's filtered signals, %.17g, and for the estimator its filter's recovery, 0/1:
// filter_reset, filter_imu_rejected, filter_rejected_LEG). FLAGS.csv is written to a
// temporary file and renamed, so a failed run leaves no partial output.
//
// A malformed log (missing column, a cell that is not a number, NaN or inf, a row with the
// wrong number of cells, t not strictly increasing, contact not 0/1, fewer than 2 samples)
// exits with status 2 and one message naming the column and row; so does a bad command line.
//
// Define JAXSLIP_DETECT_CSV_NO_MAIN before including this file to reuse its reader
// (jaxslip_csv::CsvLog) and command line (jaxslip_csv::command_line) in another program.

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <system_error>
#include <vector>

#include "jaxslip_detector.hpp"

namespace jaxslip_csv {

/// A problem with the log or the command line: one message, exit status 2.
struct LogError {
  std::string message;
};

enum class Layout { kScalar, kLegAxis, kLegJoint, kLeg, kAxis, kQuat };

/// The CSV column names of one log array (jaxslip.logs.csv_columns).
inline std::vector<std::string> columns(const std::string& key, Layout layout) {
  static const char* const kAxes[3] = {"x", "y", "z"};
  static const char* const kQuat[4] = {"w", "x", "y", "z"};
  std::vector<std::string> out;
  switch (layout) {
    case Layout::kScalar:
      out.push_back(key);
      break;
    case Layout::kLegAxis:
      for (const char* leg : jaxslip::kLegNames)
        for (const char* ax : kAxes) out.push_back(key + "_" + leg + "_" + ax);
      break;
    case Layout::kLegJoint:
      for (const char* leg : jaxslip::kLegNames)
        for (const char* j : jaxslip::kJointNames) out.push_back(key + "_" + leg + "_" + j);
      break;
    case Layout::kLeg:
      for (const char* leg : jaxslip::kLegNames) out.push_back(key + "_" + leg);
      break;
    case Layout::kAxis:
      for (const char* ax : kAxes) out.push_back(key + "_" + ax);
      break;
    case Layout::kQuat:
      for (const char* c : kQuat) out.push_back(key + "_" + c);
      break;
  }
  return out;
}

inline std::string trim(const std::string& s) {
  const char* ws = " \t\r\n\v\f";
  const std::size_t a = s.find_first_not_of(ws);
  if (a == std::string::npos) return "";
  const std::size_t b = s.find_last_not_of(ws);
  return s.substr(a, b - a + 1);
}

/// A cell as a double: empty -> NaN (refused later where the column is read), as
/// jaxslip's reader; false if it is not a decimal number.
inline bool parse_double(const std::string& cell, double& out) {
  const std::string s = trim(cell);
  if (s.empty()) {
    out = std::nan("");
    return true;
  }
  if (s.find_first_of("xX") != std::string::npos) return false;  // no hex floats
  char* end = nullptr;
  out = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size();
}

// Floating point as the exported header's (jaxslip_detector.hpp): no contraction, so that
// the gravity fallbacks below keep Python's doubles whatever -ffp-contract or -march says.
#if defined(__clang__)
#pragma float_control(push)
#pragma clang fp contract(off)
#elif defined(__GNUC__)
#pragma GCC push_options
#pragma GCC optimize("fp-contract=off")
#endif

/// jaxslip.estimate.attitude's defaults (tests/test_attitude.py checks they are Python's).
inline constexpr double kAttitudeTimeConstantS = 1.0;  ///< tau [s] (ACC_TIME_CONSTANT_S)
inline constexpr double kAttitudeFullWeightMps2 = 2.0;  ///< e_lo [m/s^2] (ACC_FULL_WEIGHT_MPS2)
inline constexpr double kAttitudeZeroWeightMps2 = 4.0;  ///< e_hi [m/s^2] (ACC_ZERO_WEIGHT_MPS2)
inline constexpr double kAttitudeGravityMps2 = 9.81;    ///< G [m/s^2] (estimate.GRAVITY_MPS2)
/// RC of jaxslip.logs.gravity_from_accelerometer's low-pass [s] (logs.GRAVITY_FROM_ACC_S).
inline constexpr double kGravityFromAccS = 1.0;

/// jaxslip.estimate.attitude.AttitudeFilter: the unit gravity direction g in B from the
/// gyro w and the specific force f (see that module for the equations and constants):
///   predict  c = w x g, p = g - dt c + dt^2 / 2 (w x c), p /= |p|;
///   correct  g = p + a (u - p), g /= |g|, u = -f / |f|, a = w_f dt / (tau + dt), where
///            w_f = 1 within e_lo of | |f| - G |, 0 beyond e_hi, linear between.
/// The first step initialises g = u ((0, 0, -1) where f = 0); dt is then unused.
class AttitudeFilter {
 public:
  /// Advances by one sample (dt = t_k - t_{k-1} [s]) and writes the estimate to g_b.
  void step(double dt, const double gyro_b[3], const double acc_b[3], double g_b[3]) {
    const double fx = acc_b[0], fy = acc_b[1], fz = acc_b[2];
    const double norm = std::sqrt(fx * fx + fy * fy + fz * fz);
    const bool reading = norm > 0.0;
    double ux = 0.0, uy = 0.0, uz = 0.0, w = 0.0;
    if (reading) {
      ux = -fx / norm, uy = -fy / norm, uz = -fz / norm;
      const double e = std::fabs(norm - kAttitudeGravityMps2);
      if (e <= kAttitudeFullWeightMps2) {
        w = 1.0;
      } else if (e >= kAttitudeZeroWeightMps2) {
        w = 0.0;
      } else {
        w = (kAttitudeZeroWeightMps2 - e) / (kAttitudeZeroWeightMps2 - kAttitudeFullWeightMps2);
      }
    }
    if (!started_) {
      started_ = true;
      if (reading) g_[0] = ux, g_[1] = uy, g_[2] = uz;
    } else {
      const double wx = gyro_b[0], wy = gyro_b[1], wz = gyro_b[2];
      const double gx = g_[0], gy = g_[1], gz = g_[2];
      const double cx = wy * gz - wz * gy, cy = wz * gx - wx * gz, cz = wx * gy - wy * gx;
      const double ddx = wy * cz - wz * cy, ddy = wz * cx - wx * cz, ddz = wx * cy - wy * cx;
      const double h = 0.5 * dt * dt;
      double px = gx - dt * cx + h * ddx;
      double py = gy - dt * cy + h * ddy;
      double pz = gz - dt * cz + h * ddz;
      double n = std::sqrt(px * px + py * py + pz * pz);
      px = px / n, py = py / n, pz = pz / n;
      if (reading && w > 0.0) {
        const double a = w * (dt / (kAttitudeTimeConstantS + dt));
        const double qx = px + a * (ux - px);
        const double qy = py + a * (uy - py);
        const double qz = pz + a * (uz - pz);
        n = std::sqrt(qx * qx + qy * qy + qz * qz);
        if (n > 0.0) px = qx / n, py = qy / n, pz = qz / n;
      }
      g_[0] = px, g_[1] = py, g_[2] = pz;
    }
    for (int c = 0; c < 3; ++c) g_b[c] = g_[c];
  }

 private:
  double g_[3] = {0.0, 0.0, -1.0};
  bool started_ = false;
};

/// Where a log's gravity direction comes from (jaxslip.logs.normalize_log's order).
enum class GravitySource { kGiven, kQuat, kImu, kAcc, kLevel };

inline const char* gravity_source_name(GravitySource g) {
  switch (g) {
    case GravitySource::kGiven:
      return "given";
    case GravitySource::kQuat:
      return "from base_quat_w";
    case GravitySource::kImu:
      return "from the gyro and accelerometer (attitude filter)";
    case GravitySource::kAcc:
      return "from the accelerometer (low-pass)";
    case GravitySource::kLevel:
      break;
  }
  return "level ground";
}

/// gravity_b = -(third row of R(q)), R(q) of jaxslip.rotations.quat_to_mat, with its
/// normalisations: the reader's q / |q|, then quat_to_mat's own (numpy's sums, in order).
inline void gravity_from_quat(const double quat[4], double g_b[3]) {
  double q[4];
  for (int c = 0; c < 4; ++c) q[c] = quat[c];
  for (int pass = 0; pass < 2; ++pass) {
    const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int c = 0; c < 4; ++c) q[c] = q[c] / norm;
  }
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  g_b[0] = -(2 * (x * z - w * y));
  g_b[1] = -(2 * (y * z + w * x));
  g_b[2] = -(1 - 2 * (x * x + y * y));
}

/// jaxslip.logs.gravity_from_accelerometer, one sample at a time: y_0 = -f_0,
/// y_k = y_{k-1} + a (-f_k - y_{k-1}), a = dt / (RC + dt); out = y / |y| (y where |y| = 0).
class AccLowpass {
 public:
  void step(double dt, const double acc_b[3], double g_b[3]) {
    if (!started_) {
      started_ = true;
      for (int c = 0; c < 3; ++c) y_[c] = -acc_b[c];
    } else {
      const double a = dt / (kGravityFromAccS + dt);
      for (int c = 0; c < 3; ++c) y_[c] = y_[c] + a * (-acc_b[c] - y_[c]);
    }
    const double norm = std::sqrt(y_[0] * y_[0] + y_[1] * y_[1] + y_[2] * y_[2]);
    const double d = norm > 0.0 ? norm : 1.0;
    for (int c = 0; c < 3; ++c) g_b[c] = y_[c] / d;
  }

 private:
  double y_[3] = {0.0, 0.0, 0.0};
  bool started_ = false;
};

#if defined(__clang__)
#pragma float_control(pop)
#elif defined(__GNUC__)
#pragma GCC pop_options
#endif

/// A CSV robot log read row by row into jaxslip::Sample, validated as jaxslip.logs.read_csv.
class CsvLog {
 public:
  /// Opens the log and resolves its columns for the exported detector.
  explicit CsvLog(const std::string& path) : path_(path), in_(std::fopen(path.c_str(), "rb")) {
    if (in_ == nullptr) fail("", "cannot read CSV log");
    std::string line;
    if (!read_line(line) || trim(line).empty()) fail("", "empty CSV file (expected a header row)");
    line_no_ = 1;
    names_ = split(trim(line));
    for (std::string& n : names_) n = trim(n);
    for (std::size_t j = 0; j < names_.size(); ++j)
      for (std::size_t k = 0; k < j; ++k)
        if (names_[k] == names_[j]) fail(names_[j], "duplicate column");
    resolve();
  }

  ~CsvLog() { std::fclose(in_); }
  CsvLog(const CsvLog&) = delete;
  CsvLog& operator=(const CsvLog&) = delete;

  /// Reads the next sample into s (false at the end of the file).
  bool next(jaxslip::Sample& s) {
    std::string line;
    while (read_line(line)) {
      ++line_no_;
      if (trim(line).empty()) continue;
      const std::vector<std::string> cells = split(line);
      if (cells.size() != names_.size())
        fail("row " + std::to_string(line_no_),
             "has " + std::to_string(cells.size()) + " cells, header has " +
                 std::to_string(names_.size()));
      values_.resize(cells.size());
      for (std::size_t j = 0; j < cells.size(); ++j) {
        if (!parse_double(cells[j], values_[j]))
          fail(names_[j], "not a number in row " + std::to_string(line_no_) + ": '" +
                              trim(cells[j]) + "'");
      }
      for (const Array& a : arrays_) {
        if (!a.present) continue;
        for (std::size_t c = 0; c < a.index.size(); ++c) {
          if (!std::isfinite(values_[a.index[c]]))
            fail(a.names[c], "NaN or inf in row " + std::to_string(line_no_));
        }
      }
      fill(s);
      ++rows_;
      return true;
    }
    if (std::ferror(in_)) fail("", "cannot read CSV log");
    if (rows_ < 2)
      fail("t", "must have at least 2 samples, got " + std::to_string(rows_));
    return false;
  }

  std::size_t rows() const { return rows_; }
  bool feet_given() const { return feet_given_; }
  bool contact_given() const { return contact_given_; }
  GravitySource gravity_source() const { return gravity_source_; }

 private:
  struct Array {
    std::string key;
    std::vector<std::string> names;
    std::vector<int> index;
    bool present = false;
  };

  [[noreturn]] void fail(const std::string& field, const std::string& problem) const {
    throw LogError{path_ + ": " + (field.empty() ? "" : field + ": ") + problem};
  }

  // One line without its end (\n or \r\n); false at the end of the file.
  bool read_line(std::string& line) {
    line.clear();
    int c;
    while ((c = std::getc(in_)) != EOF && c != '\n') line.push_back(static_cast<char>(c));
    if (c == EOF && line.empty()) return false;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    return true;
  }

  static std::vector<std::string> split(const std::string& line) {
    std::vector<std::string> out;
    std::size_t start = 0;
    for (;;) {
      const std::size_t comma = line.find(',', start);
      if (comma == std::string::npos) {
        out.push_back(line.substr(start));
        return out;
      }
      out.push_back(line.substr(start, comma - start));
      start = comma + 1;
    }
  }

  const Array& array(const std::string& key) const {
    for (const Array& a : arrays_)
      if (a.key == key) return a;
    throw LogError{"internal: no array " + key};
  }

  bool has(const std::string& key) const { return array(key).present; }

  // A per-leg 0/1 array of this row (contact, stance_planned), checked as jaxslip does.
  void copy_legs(const char* key, bool out[jaxslip::kNumLegs], const std::string& row) {
    double c[jaxslip::kNumLegs];
    copy(key, c);
    for (int i = 0; i < jaxslip::kNumLegs; ++i) {
      if (c[i] != 0.0 && c[i] != 1.0)
        fail(array(key).names[i], "must be boolean (0 or 1), row " + row);
      out[i] = c[i] == 1.0;
    }
  }

  // Which columns exist, which inputs the detector reads (jaxslip.logs.normalize_log).
  void resolve() {
    const std::pair<const char*, Layout> specs[] = {
        {"t", Layout::kScalar},           {"foot_pos_b", Layout::kLegAxis},
        {"foot_vel_b", Layout::kLegAxis}, {"foot_pos_des_b", Layout::kLegAxis},
        {"foot_vel_des_b", Layout::kLegAxis}, {"q", Layout::kLegJoint},
        {"qd", Layout::kLegJoint},        {"q_des", Layout::kLegJoint},
        {"qd_des", Layout::kLegJoint},    {"tau", Layout::kLegJoint},
        {"contact", Layout::kLeg},        {"gravity_b", Layout::kAxis},
        {"imu_gyro_b", Layout::kAxis},    {"imu_acc_b", Layout::kAxis},
        {"base_quat_w", Layout::kQuat},   {"stance_planned", Layout::kLeg},
    };
    for (const auto& [key, layout] : specs) {
      Array a;
      a.key = key;
      a.names = columns(key, layout);
      int found = 0;
      for (const std::string& n : a.names) {
        int j = static_cast<int>(names_.size()) - 1;
        while (j >= 0 && names_[j] != n) --j;
        a.index.push_back(j);
        found += j >= 0;
      }
      if (found > 0 && found < static_cast<int>(a.names.size())) {
        for (std::size_t c = 0; c < a.names.size(); ++c)
          if (a.index[c] < 0) fail(a.names[c], "missing column (needed for " + a.key + ")");
      }
      a.present = found > 0;
      arrays_.push_back(a);
    }
    if (!has("t")) fail("t", "missing column");
    const bool desired = jaxslip::Detector::kNeedsDesired;
    std::vector<std::string> foot = {"foot_pos_b", "foot_vel_b"};
    std::vector<std::string> joint = {"q", "qd"};
    if (desired) {
      foot.insert(foot.end(), {"foot_pos_des_b", "foot_vel_des_b"});
      joint.insert(joint.end(), {"q_des", "qd_des"});
    }
    auto count = [this](const std::vector<std::string>& keys) {
      int n = 0;
      for (const std::string& k : keys) n += has(k);
      return n;
    };
    const int have_foot = count(foot), have_joint = count(joint);
    if (have_foot == static_cast<int>(foot.size())) {
      feet_given_ = true;
    } else if (have_joint == static_cast<int>(joint.size())) {
      feet_given_ = false;
    } else {
      const std::vector<std::string>& keys = have_foot >= have_joint ? foot : joint;
      std::string all;
      for (const std::string& k : keys) all += (all.empty() ? "" : ", ") + k;
      for (const std::string& k : keys)
        if (!has(k)) fail(array(k).names[0], "missing column (need all of " + all + ")");
    }
    contact_given_ = has("contact");
    if (!contact_given_) {
      for (const char* k : {"q", "qd", "tau"})
        if (!has(k))
          fail(array(k).names[0],
               "missing column (contact is absent, so it is estimated from q, qd, tau)");
    }
    if (jaxslip::Detector::kNeedsImu) {  // gravity_b: given or from the IMU (below)
      for (const char* k : {"imu_gyro_b", "imu_acc_b"})
        if (!has(k))
          fail(array(k).names[0], std::string("missing column (detector '") +
                                      jaxslip::kDetectorName + "' needs " + k + ")");
    }
    if (has("gravity_b")) {
      gravity_source_ = GravitySource::kGiven;
    } else if (has("base_quat_w")) {
      gravity_source_ = GravitySource::kQuat;
    } else if (has("imu_acc_b") && has("imu_gyro_b")) {
      gravity_source_ = GravitySource::kImu;
    } else if (has("imu_acc_b")) {
      gravity_source_ = GravitySource::kAcc;
    } else {
      gravity_source_ = GravitySource::kLevel;
    }
  }

  void copy(const std::string& key, double* out) const {
    const Array& a = array(key);
    for (std::size_t c = 0; c < a.index.size(); ++c) out[c] = values_[a.index[c]];
  }

  void fill(jaxslip::Sample& s) {
    const std::string row = std::to_string(line_no_);
    const double t = values_[array("t").index[0]];
    if (rows_ > 0 && !(t > t_prev_))
      fail("t", "not strictly increasing in row " + row + " (" + std::to_string(t_prev_) +
                    " -> " + std::to_string(t) + ")");
    const double dt = rows_ > 0 ? t - t_prev_ : 0.0;  // unused by the first row
    t_prev_ = t;
    s.t = t;
    s.feet_given = feet_given_;
    if (feet_given_) {
      copy("foot_pos_b", &s.foot_pos_b[0][0]);
      copy("foot_vel_b", &s.foot_vel_b[0][0]);
      if (jaxslip::Detector::kNeedsDesired) {
        copy("foot_pos_des_b", &s.foot_pos_des_b[0][0]);
        copy("foot_vel_des_b", &s.foot_vel_des_b[0][0]);
      }
    }
    if (has("q")) copy("q", s.q);
    if (has("qd")) copy("qd", s.qd);
    if (has("q_des")) copy("q_des", s.q_des);
    if (has("qd_des")) copy("qd_des", s.qd_des);
    if (has("tau")) copy("tau", s.tau);
    s.contact_given = contact_given_;
    if (contact_given_) copy_legs("contact", s.contact, row);
    s.planned_given = has("stance_planned");  // told to the dynamic contact estimate
    if (s.planned_given) copy_legs("stance_planned", s.stance_planned, row);
    if (has("gravity_b")) {  // a unit direction, as jaxslip.logs.normalize_log makes it
      double g[3];
      copy("gravity_b", g);
      if (!jaxslip::normalize_gravity(g, s.gravity_b))
        fail("gravity_b", "must be a non-zero direction vector, row " + row);
    }
    double quat[4] = {1.0, 0.0, 0.0, 0.0};
    if (has("base_quat_w")) {  // gravity where gravity_b is absent; checked as jaxslip does
      copy("base_quat_w", quat);
      if (!(quat[0] * quat[0] + quat[1] * quat[1] + quat[2] * quat[2] + quat[3] * quat[3] > 0.0))
        fail("base_quat_w", "must be a non-zero quaternion (w, x, y, z), row " + row);
    }
    if (has("imu_gyro_b")) copy("imu_gyro_b", s.imu_gyro_b);
    if (has("imu_acc_b")) copy("imu_acc_b", s.imu_acc_b);
    switch (gravity_source_) {  // jaxslip.logs.normalize_log's fallbacks, in its order
      case GravitySource::kGiven:
        break;
      case GravitySource::kQuat:
        gravity_from_quat(quat, s.gravity_b);
        break;
      case GravitySource::kImu:
        attitude_.step(dt, s.imu_gyro_b, s.imu_acc_b, s.gravity_b);
        break;
      case GravitySource::kAcc:
        acc_lowpass_.step(dt, s.imu_acc_b, s.gravity_b);
        break;
      case GravitySource::kLevel:
        s.gravity_b[0] = 0.0, s.gravity_b[1] = 0.0, s.gravity_b[2] = -1.0;
        break;
    }
  }

  std::string path_;
  std::FILE* in_;
  std::vector<std::string> names_;
  std::vector<Array> arrays_;
  std::vector<double> values_;
  std::size_t line_no_ = 0, rows_ = 0;
  double t_prev_ = 0.0;
  bool feet_given_ = true, contact_given_ = true;
  GravitySource gravity_source_ = GravitySource::kLevel;
  AttitudeFilter attitude_;
  AccLowpass acc_lowpass_;
};

/// The detector's filtered signals, by column name (--signals).
inline std::vector<std::pair<std::string, const std::array<double, 4>*>> signals(
    const jaxslip::ThesisDetector& d) {
  return {{"dv_bar", &d.dv_bar()}, {"dp", &d.dp()}};
}
inline std::vector<std::pair<std::string, const std::array<double, 4>*>> signals(
    const jaxslip::EstimatorDetector& d) {
  return {{"slip_speed", &d.slip_speed()}};
}

/// The estimator filter's recovery columns (--signals): where it reset, rejected the IMU
/// sample, rejected each leg's innovation (jaxslip.estimate._filter, issue 30).
inline std::string recovery_header(const jaxslip::ThesisDetector&) { return ""; }
inline std::string recovery_header(const jaxslip::EstimatorDetector&) {
  std::string text = ",filter_reset,filter_imu_rejected";
  for (const char* leg : jaxslip::kLegNames) text += std::string(",filter_rejected_") + leg;
  return text;
}
inline void recovery_row(const jaxslip::ThesisDetector&, std::string&) {}
inline void recovery_row(const jaxslip::EstimatorDetector& d, std::string& text) {
  text += d.filter_reset() ? ",1" : ",0";
  text += d.filter_imu_rejected() ? ",1" : ",0";
  for (int i = 0; i < jaxslip::kNumLegs; ++i) text += d.filter_rejected()[i] ? ",1" : ",0";
}

/// Runs the exported detector over the log at in_path and writes out_path (see the top).
inline void run(const std::string& in_path, const std::string& out_path, bool with_signals) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(out_path, ec) && fs::equivalent(in_path, out_path, ec))
    throw LogError{out_path + ": is the input log; choose another output file"};
  CsvLog log(in_path);
  jaxslip::Detector detector;
  jaxslip::Sample sample;
  std::string text = "slip_LF,slip_RF,slip_LH,slip_RH";
  const auto sig = signals(detector);
  if (with_signals) {
    for (const char* leg : jaxslip::kLegNames) text += std::string(",contact_") + leg;
    for (const char* leg : jaxslip::kLegNames) text += std::string(",grf_norm_") + leg;
    for (const auto& [name, values] : sig)
      for (const char* leg : jaxslip::kLegNames) text += "," + name + "_" + leg;
    text += recovery_header(detector);
  }
  text += "\n";
  long counts[jaxslip::kNumLegs] = {0, 0, 0, 0};
  char buf[32];
  while (log.next(sample)) {
    const std::uint8_t bits = detector.step_bits(sample);
    if (bits & jaxslip::kTimeNotIncreasing)  // the reader refuses such rows first
      throw LogError{in_path + ": t: not strictly increasing"};
    for (int i = 0; i < jaxslip::kNumLegs; ++i) {
      const bool slip = (bits >> i) & 1u;
      counts[i] += slip;
      text += i ? (slip ? ",1" : ",0") : (slip ? "1" : "0");
    }
    if (with_signals) {
      for (int i = 0; i < jaxslip::kNumLegs; ++i) text += detector.contact()[i] ? ",1" : ",0";
      for (int i = 0; i < jaxslip::kNumLegs; ++i) {
        std::snprintf(buf, sizeof buf, ",%.17g", detector.grf_norm_n()[i]);
        text += buf;
      }
      for (const auto& entry : sig)
        for (int i = 0; i < jaxslip::kNumLegs; ++i) {
          std::snprintf(buf, sizeof buf, ",%.17g", (*entry.second)[i]);
          text += buf;
        }
      recovery_row(detector, text);
    }
    text += "\n";
  }
  const fs::path out(out_path);
  const std::string tmp =
      (out.parent_path() / ("." + out.filename().string() + ".detect_csv.tmp")).string();
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  bool ok = f != nullptr && std::fwrite(text.data(), 1, text.size(), f) == text.size();
  ok = f != nullptr && std::fclose(f) == 0 && ok;
  if (!ok || std::rename(tmp.c_str(), out_path.c_str()) != 0) {
    std::remove(tmp.c_str());
    throw LogError{out_path + ": cannot write"};
  }
  std::printf(
      "%s: %zu samples, detector %s (%s level, contact %s, gravity %s); flagged samples per "
      "leg:",
      in_path.c_str(), log.rows(), jaxslip::kDetectorName, log.feet_given() ? "foot" : "joint",
      log.contact_given() ? "given" : "from torques", gravity_source_name(log.gravity_source()));
  for (int i = 0; i < jaxslip::kNumLegs; ++i)
    std::printf("%s%s %ld", i ? ", " : " ", jaxslip::kLegNames[i], counts[i]);
  std::printf("; wrote %s\n", out_path.c_str());
}

/// The command line (see the top); returns the exit status.
inline int command_line(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  bool with_signals = false;
  std::vector<std::string> paths;
  for (const std::string& a : args) {
    if (a == "--signals") {
      with_signals = true;
    } else if (a == "-h" || a == "--help") {
      std::printf("usage: detect_csv LOG.csv FLAGS.csv [--signals]\nRuns the exported jaxslip "
                  "detector (%s) over a CSV robot log and writes slip flags (detect_csv.cpp).\n",
                  jaxslip::kDetectorName);
      return 0;
    } else {
      paths.push_back(a);
    }
  }
  if (paths.size() != 2) {
    std::fprintf(stderr, "usage: detect_csv LOG.csv FLAGS.csv [--signals]\n");
    return 2;
  }
  try {
    run(paths[0], paths[1], with_signals);
  } catch (const LogError& err) {
    std::fprintf(stderr, "detect_csv: error: %s\n", err.message.c_str());
    return 2;
  } catch (const std::exception& err) {
    std::fprintf(stderr, "detect_csv: error: %s\n", err.what());
    return 2;
  }
  return 0;
}

}  // namespace jaxslip_csv

#ifndef JAXSLIP_DETECT_CSV_NO_MAIN
int main(int argc, char** argv) { return jaxslip_csv::command_line(argc, argv); }
#endif

