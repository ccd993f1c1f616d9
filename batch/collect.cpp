#include "batch/collect.h"

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "batch/runner.h"
#include "io/atomic_file.h"
#include "io/image_io.h"
#include "recon/pipeline.h"

namespace fs = std::filesystem;

namespace iic {

namespace {

const char* const kMethods[] = {"hio", "dip", "auto"};
const char* const kFields[] = {"registered_error", "data_error", "wall_seconds"};

std::string joined(const std::vector<std::string>& v, const char* sep) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? sep : "") + v[i];
  return s;
}

// One row: the item, its status, and per method its errors and time.
nlohmann::json item_row(const std::string& batch_dir, const BatchItem& it) {
  const ItemStatus st = item_status(batch_dir, it);
  nlohmann::json row = {{"name", it.name},   {"kind", it.kind},       {"inputs", it.inputs},
                        {"roi", it.roi},     {"set", it.sets},        {"status", status_name(st)}};
  const fs::path d = item_dir(batch_dir, it);
  if (st == ItemStatus::kFailed) {
    std::ifstream f(d / "failed.json");
    const auto j = nlohmann::json::parse(f, nullptr, false);
    if (!j.is_discarded()) row["exit_status"] = j.value("exit_status", -1), row["error"] = j.value("error", "");
  }
  if (st != ItemStatus::kDone) return row;
  std::ifstream f(d / "summary.json");
  const auto j = nlohmann::json::parse(f, nullptr, false);
  if (j.is_discarded() || !j.contains("reconstruction")) return row;
  row["wall_seconds"] = j.value("wall_seconds", 0.0);
  const nlohmann::json methods = j["reconstruction"].value("methods", nlohmann::json::object());
  for (const auto& [m, v] : methods.items()) {
    nlohmann::json mj;
    for (const char* k : kFields)
      if (v.contains(k)) mj[k] = v[k];
    if (v.contains("choice")) mj["choice"] = v["choice"];
    row["methods"][m] = mj;
  }
  return row;
}

std::string number(const nlohmann::json& v) {
  if (!v.is_number()) return "";
  std::ostringstream s;
  s.precision(4);
  s << v.get<double>();
  return s.str();
}

std::string csv_field(std::string s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

std::string first_line(const std::string& s) {
  std::string t = s;
  while (!t.empty() && (t.back() == '\n' || t.back() == ' ')) t.pop_back();
  const auto nl = t.rfind('\n');  // the last line of the log is the error
  return nl == std::string::npos ? t : t.substr(nl + 1);
}

// The columns: per method present, each field.
std::vector<std::string> method_columns(const nlohmann::json& rows) {
  std::set<std::string> present;
  for (const auto& r : rows)
    if (r.contains("methods"))
      for (const auto& [m, v] : r["methods"].items()) present.insert(m);
  std::vector<std::string> cols;
  for (const char* m : kMethods)
    if (present.count(m))
      for (const char* k : kFields) cols.push_back(std::string(m) + "." + k);
  return cols;
}

std::string method_value(const nlohmann::json& r, const std::string& col) {
  const auto dot = col.find('.');
  const std::string m = col.substr(0, dot), k = col.substr(dot + 1);
  if (!r.contains("methods") || !r["methods"].contains(m) || !r["methods"][m].contains(k)) return "";
  return number(r["methods"][m][k]);
}

// Only the columns some row has a value in (no registered error without a truth).
std::vector<std::string> filled_columns(const nlohmann::json& rows, const std::vector<std::string>& cols) {
  std::vector<std::string> kept;
  for (const auto& c : cols)
    for (const auto& r : rows)
      if (!method_value(r, c).empty()) {
        kept.push_back(c);
        break;
      }
  return kept;
}

std::string table_csv(const nlohmann::json& rows, const std::vector<std::string>& cols) {
  std::ostringstream s;
  s << "name,kind,inputs,roi,set,status,exit_status,error";
  for (const auto& c : cols) s << "," << c;
  s << "\n";
  for (const auto& r : rows) {
    s << csv_field(r["name"]) << "," << r["kind"].get<std::string>() << ","
      << csv_field(joined(r["inputs"].get<std::vector<std::string>>(), ";")) << "," << csv_field(r["roi"]) << ","
      << csv_field(joined(r["set"].get<std::vector<std::string>>(), ";")) << "," << r["status"].get<std::string>() << ","
      << (r.contains("exit_status") ? std::to_string(r["exit_status"].get<int>()) : "") << ","
      << csv_field(first_line(r.value("error", "")));
    for (const auto& c : cols) s << "," << method_value(r, c);
    s << "\n";
  }
  return s.str();
}

std::string table_md(const nlohmann::json& rows, const std::vector<std::string>& cols, const CollectSummary& c) {
  std::ostringstream s;
  s << "# Batch\n\n" << c.items << " items: " << c.done << " done, " << c.failed << " failed, " << c.pending
    << " pending.\n\n| item | status | input | overrides |";
  for (const auto& col : cols) s << " " << col << " |";
  s << "\n|";
  for (size_t k = 0; k < 4 + cols.size(); ++k) s << "---|";
  s << "\n";
  for (const auto& r : rows) {
    std::string status = r["status"];
    if (r.contains("exit_status")) status += " (exit " + std::to_string(r["exit_status"].get<int>()) + ")";
    s << "| " << r["name"].get<std::string>() << " | " << status << " | "
      << joined(r["inputs"].get<std::vector<std::string>>(), ", ") << (r["roi"] == "" ? "" : " (roi " + r["roi"].get<std::string>() + ")")
      << " | " << joined(r["set"].get<std::vector<std::string>>(), ", ") << " |";
    for (const auto& col : cols) s << " " << method_value(r, col) << " |";
    s << "\n";
  }
  return s.str();
}

// `name` in lines of at most `width` characters (a long item name whole,
// not cut at the tile's edge).
std::string wrapped(const std::string& name, size_t width) {
  std::string out;
  for (size_t i = 0; i < name.size(); i += width) out += (i ? "\n" : "") + name.substr(i, width);
  return out;
}

// A tile's title: the method, and its error (registered against the truth
// where one was given, else the data error), as batch.md has them.
std::string method_title(const nlohmann::json& row, const std::string& method) {
  std::string title = method;
  const std::string reg = method_value(row, method + ".registered_error");
  const std::string data = method_value(row, method + ".data_error");
  if (!reg.empty()) title += "\nregistered error " + reg;
  else if (!data.empty()) title += "\ndata error " + data;
  return title;
}

// One row per done item: its name (whole, wrapped) in the first column,
// then its reconstructions, each titled with its method and error.
void write_batch_montage(const std::string& path, const std::string& batch_dir, const Manifest& m,
                         const nlohmann::json& table) {
  constexpr int kTile = 128;
  std::vector<cv::Mat> rows;
  for (size_t k = 0; k < m.items.size(); ++k) {
    const BatchItem& it = m.items[k];
    if (table[k]["status"] != status_name(ItemStatus::kDone)) continue;
    std::vector<std::pair<std::string, cv::Mat>> tiles{{"item\n" + wrapped(it.name, 16), cv::Mat(8, 8, CV_8U, cv::Scalar(255))}};
    for (const char* meth : kMethods) {
      const fs::path png = fs::path(item_dir(batch_dir, it)) / (std::string("recon_") + meth + ".png");
      if (!fs::exists(png)) continue;
      cv::Mat img = cv::imread(png.string(), cv::IMREAD_GRAYSCALE);
      if (!img.empty()) tiles.emplace_back(method_title(table[k], meth), img);
    }
    if (tiles.size() > 1) rows.push_back(labelled_row(tiles, kTile));
  }
  if (rows.empty()) return;
  int width = 0;
  for (const auto& r : rows) width = std::max(width, r.cols);
  for (auto& r : rows)
    if (r.cols < width) cv::copyMakeBorder(r, r, 0, 0, 0, width - r.cols, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::Mat all;
  cv::vconcat(rows, all);
  write_png_8u(path, all);
}

}  // namespace

CollectSummary collect_batch(const std::string& batch_dir) {
  const Manifest m = read_batch_plan(batch_dir);
  CollectSummary c;
  nlohmann::json rows = nlohmann::json::array();
  for (const auto& it : m.items) {
    rows.push_back(item_row(batch_dir, it));
    const std::string st = rows.back()["status"];
    ++c.items;
    (st == "done" ? c.done : st == "failed" ? c.failed : c.pending)++;
  }
  const std::vector<std::string> cols = filled_columns(rows, method_columns(rows));
  const fs::path d(batch_dir);
  write_text_atomically((d / "batch.csv").string(), table_csv(rows, cols));
  write_text_atomically((d / "batch.md").string(), table_md(rows, cols, c));
  const nlohmann::json j = {{"items", c.items}, {"done", c.done}, {"failed", c.failed}, {"pending", c.pending}, {"rows", rows}};
  write_text_atomically((d / "batch.json").string(), j.dump(2) + "\n");
  write_batch_montage((d / "montage.png").string(), batch_dir, m, rows);
  return c;
}

}  // namespace iic
