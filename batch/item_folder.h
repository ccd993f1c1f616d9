#pragma once
// An item's folder DIR/items/NAME, made and cleaned so that a batch never
// writes outside its folder and never deletes what it did not write.
//
// The batch makes the folder itself (never its parents beyond DIR/items)
// and marks it with the file .iic-item. A folder without the mark was made
// by someone else: the item is refused and nothing in it is touched. Redoing
// an unfinished item removes only the files iic writes there (results,
// previews, tables, logs and their temporaries, by their extensions), never
// a subfolder, and never follows a link (a link is removed as a link).
#include <string>

#include "io/error.h"

namespace iic {

// A folder the batch must not write into: a link, outside DIR/items, not made by iic.
class FolderRefused : public RunError {
 public:
  using RunError::RunError;
};

// The item's folder, checked to lie directly inside DIR/items and not to
// be a link. Throws FolderRefused naming the folder otherwise.
std::string checked_item_dir(const std::string& batch_dir, const std::string& name);

// Makes the folder (marked) or, if it exists and carries the mark, removes
// the files of an earlier attempt. Throws FolderRefused for an unmarked
// folder or a link, RunError for a folder that cannot be made or written.
void prepare_item_folder(const std::string& dir);

// Whether a file of this name is one iic writes into an item's folder.
bool is_tool_output(const std::string& filename);

inline constexpr const char* kItemMark = ".iic-item";

}  // namespace iic
