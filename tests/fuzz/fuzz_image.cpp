// libFuzzer target: the image reader must turn any bytes into an image or an
// InputError, never a crash.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

#include "io/error.h"
#include "io/image_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string base = "/tmp/iic-fuzz-" + std::to_string(getpid());
  for (const char* ext : {".tiff", ".png"}) {
    const std::string path = base + ext;
    FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) return 0;
    std::fwrite(data, 1, size, f);
    std::fclose(f);
    try {
      cv::Mat m = iic::read_image(path);
      iic::require_finite(m, path);
      iic::FrameSource src({path});
      for (size_t i = 0; i < src.size() && i < 4; ++i) src.read(i);
    } catch (const iic::InputError&) {
    }
    std::remove(path.c_str());
  }
  return 0;
}
