#include "modules/common/image.h"

#include <sstream>

namespace touchdown {

Status ValidateMonoImage(const cv::Mat& image, int w, int h) {
  std::ostringstream err;
  if (image.empty()) {
    err << "image is empty";
  } else if (image.channels() != 1 || (image.depth() != CV_8U && image.depth() != CV_16U)) {
    err << "image must be 8- or 16-bit single-channel, got " << image.channels()
        << " channel(s) of depth " << image.depth();
  } else if ((w > 0 && image.cols != w) || (h > 0 && image.rows != h)) {
    err << "image is " << image.cols << "x" << image.rows << ", expected " << w << "x" << h;
  }
  return err.str().empty() ? Status::Ok() : Status::Error(err.str());
}

cv::Mat ToFloatGrey(const cv::Mat& image) {
  cv::Mat out;
  image.convertTo(out, CV_32F, image.depth() == CV_16U ? 1.0 / 257.0 : 1.0);
  return out;
}

}  // namespace touchdown
