// The separation angle of one surface-flow profile already on disk (a `dragsim surface`
// CSV, or any table with the same columns), fitted as in replay/separation.hpp.
#pragma once
#include <string>

namespace dragsim {

// Reads CSV_PATH: a header naming at least theta_deg, count and u_theta (any order; other
// columns are ignored), then one row per bin, theta_deg the bin centre from the rear folded
// onto [0, 180] and increasing, count the grains in the bin, u_theta their mean velocity
// ("nan" where the bin is empty). Fits theta0 and A, with a residual-bootstrap error (one
// profile has no groups to resample), prints one line and writes OUT_STEM.json (default:
// the CSV path without its extension, plus "_separation"). Returns 0. Throws InputError
// naming the file and line for a missing file, a missing column, a non-numeric cell, theta
// outside [0, 180] or not increasing, a negative count, or fewer than 4 bins with grains.
int surface_profile_command(const std::string& csv_path, const std::string& out_stem = "");

}  // namespace dragsim
