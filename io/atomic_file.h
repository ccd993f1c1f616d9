#pragma once
// Atomic output: every result file is written to a temporary beside its final
// name and renamed into place, so an interrupted run never leaves a
// half-written file and never damages an earlier result of the same name.
#include <functional>
#include <string>

namespace iic {

// Calls write(tmp_path) with a temporary path that keeps `path`'s extension
// (encoders choose the format by extension), then renames it onto `path`.
// Throws RunError (and removes the temporary) if writing or renaming fails.
void write_atomically(const std::string& path,
                      const std::function<void(const std::string& tmp_path)>& write);

void write_text_atomically(const std::string& path, const std::string& text);

// Creates the folder (and parents) or throws InputError naming it.
void ensure_directory(const std::string& dir);

}  // namespace iic
