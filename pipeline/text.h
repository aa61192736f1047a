#pragma once
// Small text helpers for the parsers (seed files, command-line values).
#include <optional>
#include <string>
#include <vector>

namespace psm {

//! The whole of `text` as a number (std::stod syntax, so "nan" and "inf" parse); nullopt when any character is left.
std::optional<double> parse_double(const std::string& text);
std::string trim(const std::string& text);

//! Organ name as a file-name stem: letters, digits, '-' and '_' kept, anything else '_'; "organ" when empty.
std::string file_stem(const std::string& organ);
//! Fields between `sep`, each trimmed; a trailing separator gives a trailing empty field.
std::vector<std::string> split(const std::string& text, char sep);

}  // namespace psm
