#include "batch/item_folder.h"

#include <filesystem>
#include <fstream>

#include "batch/manifest.h"
#include "io/error.h"

namespace fs = std::filesystem;

namespace iic {

namespace {

bool is_link(const fs::path& p) {
  std::error_code ec;
  return fs::is_symlink(fs::symlink_status(p, ec));
}

void write_mark(const fs::path& dir) {
  std::ofstream f(dir / kItemMark);
  f << "made by iic batch: the files of an unfinished run here may be removed when the item is redone\n";
  f.close();
  if (!f) throw RunError("cannot write " + (dir / kItemMark).string() + " (disk full or read-only?)");
}

void remove_earlier_outputs(const fs::path& dir) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    const bool file_or_link = is_link(e.path()) || e.is_regular_file(ec);
    if (file_or_link && is_tool_output(name)) fs::remove(e.path(), ec);  // a link itself, not its target
  }
  if (ec) throw RunError("cannot clean " + dir.string() + " for a new attempt: " + ec.message());
}

}  // namespace

bool is_tool_output(const std::string& filename) {
  if (filename == kItemMark) return false;
  if (filename.rfind(".tmp-", 0) == 0) return true;  // write_atomically's temporaries
  const std::string ext = fs::path(filename).extension().string();
  for (const char* e : {".tiff", ".png", ".csv", ".json", ".md", ".yaml", ".txt"})
    if (ext == e) return true;
  return false;
}

std::string checked_item_dir(const std::string& batch_dir, const std::string& name) {
  const fs::path items = fs::path(batch_dir) / "items";
  const std::string why = unsafe_name_reason(name);
  if (!why.empty()) throw FolderRefused("item name '" + name + "' refused: " + why);
  const fs::path dir = items / name;
  if (is_link(dir)) throw FolderRefused(dir.string() + " is a link, not a folder iic made; refused (nothing written)");
  std::error_code ec;
  const fs::path real_items = fs::weakly_canonical(items, ec);
  const fs::path real_dir = fs::weakly_canonical(dir, ec);
  if (ec || real_dir.parent_path() != real_items)
    throw FolderRefused(dir.string() + " does not lie inside " + items.string() + "; refused (nothing written)");
  return dir.string();
}

void prepare_item_folder(const std::string& dir_text) {
  const fs::path dir(dir_text);
  if (is_link(dir)) throw FolderRefused(dir_text + " is a link, not a folder iic made; refused (nothing written)");
  std::error_code ec;
  if (fs::create_directory(dir, ec)) {
    try {
      return write_mark(dir);
    } catch (const RunError&) {
      fs::remove(dir / kItemMark, ec), fs::remove(dir, ec);  // ours and empty: no unmarked folder left behind
      throw;
    }
  }
  if (ec) throw RunError("cannot make " + dir_text + ": " + ec.message());
  if (!fs::is_directory(dir)) throw FolderRefused(dir_text + " exists and is not a folder; refused (nothing touched)");
  if (!fs::exists(dir / kItemMark))
    throw FolderRefused(dir_text + " exists but was not made by iic batch (no " + kItemMark +
                   "); move it away to redo the item (nothing in it was touched)");
  remove_earlier_outputs(dir);
}

}  // namespace iic
