# The rig's web page (web_page.h, docs/web.md): served by handscand over cpp-httplib, its files
# (page/) and Debian's Chart.js compiled in.
set(web_assets
  "/index.html|${CMAKE_CURRENT_SOURCE_DIR}/page/index.html|html"
  "/login.html|${CMAKE_CURRENT_SOURCE_DIR}/page/login.html|html"
  "/app.js|${CMAKE_CURRENT_SOURCE_DIR}/page/app.js|js"
  "/style.css|${CMAKE_CURRENT_SOURCE_DIR}/page/style.css|css"
  "/view3d.js|${CMAKE_CURRENT_SOURCE_DIR}/page/view3d.js|js"
  "/chart.js|/usr/share/javascript/chart.js/chart.min.js|js"
  "/three.js|/usr/share/javascript/three/three.min.js|js"
  "/orbit.js|/usr/share/javascript/three/examples/js/controls/OrbitControls.js|js"
  "/ply.js|/usr/share/javascript/three/examples/js/loaders/PLYLoader.js|js")
set(web_asset_files)
foreach(a ${web_assets})
  string(REPLACE "|" ";" parts "${a}")
  list(GET parts 1 f)
  if(EXISTS ${f})
    list(APPEND web_asset_files ${f})
  endif()
endforeach()
string(REPLACE ";" "," web_assets_arg "${web_assets}")
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp
  COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp "-DASSETS=${web_assets_arg}"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
  DEPENDS ${web_asset_files} ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
  COMMENT "web page: embedding daemon/web/page" VERBATIM)

add_library(handscan_web web_auth.cpp web_page.cpp ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp)
target_include_directories(handscan_web PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handscan_web
  PUBLIC handscan_service
  PRIVATE handscan_httplib handscan_warnings spdlog::spdlog nlohmann_json::nlohmann_json)
