// Small helpers the CLI's preview and bench commands share: a default camera, lights and a background.
#pragma once

#include <string>

#include "yk6d/renderer/renderer.hpp"

namespace yk6d::app {

// Loads an image file (any OpenCV format) and uploads it as a background; throws Failure naming the file.
renderer::TextureHandle uploadBackgroundFile(renderer::Renderer& r, const std::string& path);
// First image of the bundled backgrounds folder.
std::string defaultBackgroundPath();
// Camera with a 60 degree horizontal field of view, principal point at the image centre.
geometry::PinholeCamera defaultCamera(int width, int height);
// Key, fill and back light around the camera (camera frame).
std::vector<renderer::Light> defaultLights(int count);

}  // namespace yk6d::app
