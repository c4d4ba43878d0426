// The web page's files (daemon/web/page, and Chart.js from Debian's libjs-chart.js), compiled
// into handscand at build time (embed_assets.cmake): the page works with no network and no
// files beside the program.
#pragma once

#include <string_view>

namespace handscan::web {

struct Asset {
  std::string_view url;   // "/app.js"
  std::string_view type;  // its Content-Type
  std::string_view data;
};

// The file served at `url`, nullptr when there is none.
const Asset* findAsset(std::string_view url);

}  // namespace handscan::web
