#include "skystitch/util/csv.h"

#include <cerrno>
#include <cstdarg>
#include <cstdlib>
#include <sstream>

namespace skystitch {

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> fields;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, ',')) fields.push_back(field);
  if (!line.empty() && line.back() == ',') fields.emplace_back();
  return fields;
}

std::string trim_field(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const size_t e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

bool parse_double(const std::string& text, double* value) {
  const std::string t = trim_field(text);
  if (t.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(t.c_str(), &end);
  if (end != t.c_str() + t.size() || errno == ERANGE) return false;
  *value = v;
  return true;
}

bool parse_int64(const std::string& text, int64_t* value) {
  const std::string t = trim_field(text);
  if (t.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(t.c_str(), &end, 10);
  if (end != t.c_str() + t.size() || errno == ERANGE) return false;
  *value = v;
  return true;
}

Result<std::unique_ptr<CsvWriter>> CsvWriter::open(const std::string& path, const std::string& header) {
  std::FILE* file = std::fopen(path.c_str(), "w");
  if (!file) return Status::error(path + ": cannot create file");
  std::fprintf(file, "%s\n", header.c_str());
  return std::unique_ptr<CsvWriter>(new CsvWriter(path, file));
}

CsvWriter::~CsvWriter() { close(); }

void CsvWriter::line(const char* format, ...) {
  if (!file_) return;
  va_list args;
  va_start(args, format);
  std::vfprintf(file_, format, args);
  va_end(args);
  std::fputc('\n', file_);
}

Status CsvWriter::close() {
  if (!file_) return Status();
  const bool ok = std::ferror(file_) == 0;
  const bool closed = std::fclose(file_) == 0;
  file_ = nullptr;
  return ok && closed ? Status() : Status::error(path_ + ": write failed");
}

}  // namespace skystitch
