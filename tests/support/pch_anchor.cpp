// The file the tests' precompiled-header anchors compile (cmake/pch.cmake, tests/CMakeLists.txt):
// the anchors exist for their precompiled headers, which every test reuses; this file is empty.
