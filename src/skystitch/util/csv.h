// Plain numeric CSV files: field splitting, strict number parsing, and a line-by-line writer.
// skystitch's CSVs hold only numbers, so there is no quoting.
#pragma once

#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "skystitch/util/status.h"

namespace skystitch {

// Splits one CSV line on commas; a trailing comma gives a trailing empty field.
std::vector<std::string> split_csv_line(const std::string& line);
// Parses a whole field (surrounding blanks allowed) as a double ("nan" and "inf" allowed); false on
// anything else.
bool parse_double(const std::string& text, double* value);
bool parse_int64(const std::string& text, int64_t* value);
// The field without surrounding blanks and carriage return.
std::string trim_field(const std::string& text);

// Writes a CSV file line by line, so that long recordings need no memory for their rows.
class CsvWriter {
 public:
  ~CsvWriter();
  CsvWriter(const CsvWriter&) = delete;
  CsvWriter& operator=(const CsvWriter&) = delete;

  // Creates `path` and writes the header line.
  static Result<std::unique_ptr<CsvWriter>> open(const std::string& path, const std::string& header);
  // Appends one printf-formatted line (the newline is added).
  void line(const char* format, ...) __attribute__((format(printf, 2, 3)));
  // Flushes and closes; reports any write error of the whole file. Also done on destruction.
  Status close();

 private:
  CsvWriter(std::string path, std::FILE* file) : path_(std::move(path)), file_(file) {}
  std::string path_;
  std::FILE* file_;
};

}  // namespace skystitch
