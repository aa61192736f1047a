#pragma once
// One-line text of an ITK exception (ITK's descriptions span several lines and carry source locations).
#include <itkMacro.h>

#include <string>

namespace psm::itk_bridge {

inline std::string one_line(const itk::ExceptionObject& e) {
  std::string s = e.GetDescription();
  for (char& c : s)
    if (c == '\n' || c == '\r') c = ' ';
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

}  // namespace psm::itk_bridge
