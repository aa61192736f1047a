#include "pipeline/volume.h"

#include <algorithm>
#include <cmath>

namespace psm {

const char* modality_name(Modality m) {
  switch (m) {
    case Modality::CT: return "CT";
    case Modality::MR: return "MR";
    case Modality::Unknown: break;
  }
  return "unknown";
}

}  // namespace psm
