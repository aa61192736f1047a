#pragma once
// Seed input: 3D Slicer Markups JSON (.mrk.json, LPS or RAS), CSV, and "organ:x,y,z" strings. All returned in LPS mm.
#include <filesystem>
#include <optional>
#include <string>

#include "pipeline/seeds.h"
#include "pipeline/volume.h"
#include "stages/ingest/ingest_options.h"

namespace psm {

//! Reads a Slicer Markups JSON file. Each markups node with control points becomes one OrganSeeds named by the node's
//! `name` (a trailing "_seeds" dropped) unless `organ` is given. RAS points are converted (x, y negated).
//! \throw InputNotFound, IoError (not JSON), InvalidSeeds (no points, unknown coordinateSystem, non-mm units, NaN).
SeedSet read_markups_json(const std::filesystem::path& file, const std::optional<std::string>& organ = {});

//! Reads CSV seeds: a header line naming columns `organ,x,y,z` (optional `label`, optional `frame` = LPS|RAS per row),
//! `#` comments; `# frame: RAS` before the header sets the default frame for rows without one (default LPS).
SeedSet read_seed_csv(const std::filesystem::path& file, const std::optional<std::string>& organ = {});

//! Parses "organ:x,y,z" (mm, in `frame`). \throw InvalidSeeds on a malformed string or non-finite numbers.
OrganSeeds parse_seed_arg(const std::string& text, Frame frame);

//! Reads a seed file by its extension (.json → markups, .csv → CSV).
SeedSet read_seed_file(const std::filesystem::path& file, const std::optional<std::string>& organ = {});

//! Merges seed sets: organs of the same name are joined.
void merge_seeds(SeedSet& into, const SeedSet& more);

//! Rejects seeds that are NaN, outside the volume, closer than options.seed_border_margin_mm to its boundary, or (CT)
//! in air. Messages name the organ, the seed's label, its LPS position and the volume's extent.
//! \throw InvalidSeeds
void validate_seeds(const SeedSet& seeds, const Exam& exam, const IngestOptions& options);

//! Writes one organ's seeds as a 3D Slicer Markups JSON file (Fiducial node named "<organ>_seeds", LPS, mm).
//! \throw OutputError
void write_markups_json(const OrganSeeds& seeds, const std::filesystem::path& file);

}  // namespace psm
