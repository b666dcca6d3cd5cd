/*
 * omnihinf core: the build's configuration, included first by oh_core.h.
 *
 * The package's own build (the Python binding) uses this default: double precision,
 * every design compiled in. An exported folder (`omnihinf codegen`) gets its own
 * oh_config.h, generated from the export's description, which may define
 *   OMNIHINF_FLOAT32       the real type is float (single precision)
 *   OMNIHINF_NO_DISCRETE   the sampled-data design is left out (a continuous-design
 *                          export; saves flash)
 */
#ifndef OMNIHINF_OH_CONFIG_H
#define OMNIHINF_OH_CONFIG_H
#endif
