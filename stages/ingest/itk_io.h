#pragma once
// ITK I/O helpers shared by the ITK translation units: factory registration and one-line exception text.
#include <itkMacro.h>
#include <itkMetaImageIOFactory.h>
#include <itkNiftiImageIOFactory.h>
#include <itkNrrdImageIOFactory.h>

#include <mutex>
#include <string>

namespace psm::itk_bridge {

//! Registers the NIfTI, NRRD and MetaImage IO factories once (psmesh does not use ITK_USE_FILE's auto-registration).
inline void register_file_factories() {
  static std::once_flag once;
  std::call_once(once, [] {
    itk::NiftiImageIOFactory::RegisterOneFactory();
    itk::NrrdImageIOFactory::RegisterOneFactory();
    itk::MetaImageIOFactory::RegisterOneFactory();
  });
}

//! One-line text of an ITK exception (ITK's descriptions span several lines and carry source locations).
inline std::string one_line(const itk::ExceptionObject& e) {
  std::string s = e.GetDescription();
  for (char& c : s)
    if (c == '\n' || c == '\r') c = ' ';
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

}  // namespace psm::itk_bridge
