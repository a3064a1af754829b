#pragma once
#include <string>
#include <vector>

namespace scl::app {
struct EmbeddedConfig {
  const char* name;  ///< path under configs/ without .yaml
  const char* text;
};
const std::vector<EmbeddedConfig>& embedded_configs();
const char* default_config_name();
}  // namespace scl::app
