#pragma once
// glTF 2.0 binary (.glb) export of the organ surfaces for viewers, web pages and game engines (three.js, Babylon.js,
// Blender, Unity, Unreal, 3D Slicer). Coordinates are converted to glTF's frame by export/gltf_frame.h (metres,
// +Y = superior, +Z = anterior); the matrix back to scanner LPS millimetres and the exam's provenance are written into
// asset.extras, so a consumer can place the meshes back on the CT/MR. Optional KHR_draco_mesh_compression: Draco 1.5
// is called directly (tinygltf is built without it) and every compressed primitive is decoded again to measure the
// real position error.
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/mesh.h"

namespace psm {

struct GltfOptions {
  bool normals = true;           //!< area-weighted vertex normals (unit length, glTF frame) as NORMAL
  bool draco = false;            //!< KHR_draco_mesh_compression (then also in extensionsUsed and extensionsRequired)
  int draco_position_bits = 14;  //!< position quantisation bits, 8..30, on ONE grid shared by all organs: origin = min
                                 //!< corner of all organs, range = their largest extent, so organs that touch stay
                                 //!< gap-free. Step = range / (2^bits - 1); 14 bits over a 300 mm abdomen ~ 0.018 mm.
                                 //!< Past ~24 bits float32 rounding, not the grid, limits the precision.
  int draco_normal_bits = 10;    //!< octahedral normal quantisation bits, 2..30 (Draco's limits)
  int draco_speed = 5;           //!< Draco encoder (and decoder) speed 0..10, 0 = best compression
};

//! Colour and PBR parameters of one organ's material (glTF metallic-roughness; linear RGBA in 0..1, alpha < 1 makes
//! the material alphaMode BLEND).
struct OrganLook {
  std::string organ;
  std::array<float, 4> base_color_rgba{1, 1, 1, 1};
  float metallic = 0;
  float roughness = 0.6f;
};

//! Exam identification, written verbatim into asset.extras (empty strings are written as empty strings).
struct GltfProvenance {
  std::string exam_sha256, exam_name, series_instance_uid, study_instance_uid, psmesh_version;
};

struct GltfResult {
  std::uint64_t file_bytes = 0;
  std::array<double, 16> gltf_to_lps_mm{};  //!< column-major, also in asset.extras["gltf_to_lps_mm"]
  double draco_quantisation_step_mm = 0;    //!< grid step of the shared position quantisation (0 without Draco)
  double draco_max_position_error_mm = 0;   //!< MEASURED by decoding the written Draco buffers with Draco's decoder
                                            //!< and comparing every decoded vertex with its input vertex (LPS mm,
                                            //!< float32 rounding included); 0 without Draco
  std::vector<std::uint64_t> draco_bytes_per_organ;  //!< compressed primitive sizes, in organ order (empty without)
};

//! Writes `organs` as one .glb: one scene, one node per organ (node, mesh and material named after the organ), one
//! triangle primitive per mesh with POSITION (float32, accessor min/max), NORMAL (options.normals) and uint32 indices;
//! the material comes from `looks` (matched by organ name), else from default_organ_colour(). Without Draco each
//! organ's vertices are written in input order, so accessor element i is input vertex i converted to glTF. With Draco
//! the accessors describe the decoded data (Draco may reorder vertices). asset.extras holds the provenance fields,
//! "gltf_to_lps_mm" (16 numbers, column-major) and a one-line description of the frame. The file is written
//! atomically (sibling temporary file renamed into place).
//! \pre every organ has a unique non-empty name, >= 1 triangle, finite vertices and indices in range; every look names
//! one of the organs, at most once, with colour, metallic and roughness in [0, 1]; options in the documented ranges.
//! \throw psm::InvalidInput on a violated precondition (or when Draco's round trip does not reproduce an organ's
//! triangles at the requested bits); psm::OutputError when the file cannot be written; psm::InternalError when Draco
//! fails.
GltfResult write_glb(const std::vector<SurfaceMesh>& organs, const std::vector<OrganLook>& looks,
                     const GltfProvenance& provenance, const GltfOptions& options, const std::filesystem::path& file);

//! Default RGBA colour (alpha 1) of an organ, from 3D Slicer's GenericAnatomyColors lookup table (the colours Slicer
//! and MONAI Label give these structures; sRGB there, converted to linear here because glTF's baseColorFactor is
//! linear, so a glTF viewer shows Slicer's shade): liver, spleen, kidney_left,
//! kidney_right, pancreas, gallbladder, stomach, aorta, inferior_vena_cava, portal_vein, duodenum, esophagus, colon,
//! small_bowel, urinary_bladder, adrenal glands, lungs, heart, bone, ... Names are matched case-insensitively with
//! spaces and hyphens read as underscores ("Left Kidney" = "left_kidney" = "kidney_left"). Unknown names get one of
//! Slicer's 16 generic region colours, chosen by a stable hash of the name.
std::array<float, 4> default_organ_colour(const std::string& organ);

}  // namespace psm
