// The MuJoCo plant's engine plugin (docs/performance.md, "One supported way to be fast"): a
// passive-force plugin whose compute and advance callbacks hand the plant's compiled kernel the
// arrays of the mjData they are called with.
//
// Compiled at first use against the installed MuJoCo's own headers (so mjData's layout is the
// installed version's) by fwa_mj/plants/mujoco/stepping/plugin.py, which passes the context's
// layout as macros (FWA_*, from fwa_mj/plants/mujoco/stepping/layout.py) and loads the library
// with mj_loadPluginLibrary; the library registers the plugin when it is loaded.
//
// Each instance's context is the plant's int64 array `ci`, whose address the plant writes into
// mjData.plugin_data; an mjData without one (a new or copied mjData, another user of the model)
// and a plant that is not stepping (ci[FWA_CI_ARMED] == 0) are left alone. The kernel's address
// is ci[FWA_CI_KERNEL] (a numba cfunc, fwa_mj/plants/mujoco/stepping/compiled.py, whose
// SIGNATURE is fwa_kernel's); the buffers' addresses follow from ci[FWA_CI_P0], passed as
// typed pointer tables.

#include <stddef.h>
#include <stdint.h>

#include <mujoco/mjplugin.h>
#include <mujoco/mujoco.h>

#ifndef FWA_PLUGIN_NAME
#error "FWA_PLUGIN_NAME and the context layout are given by plugin.py"
#endif
#if FWA_ABI != 1
#error "fwa_kernel below is ABI 1 (compiled.py, ABI)"
#endif

_Static_assert(sizeof(mjtNum) == sizeof(double), "the kernels are compiled for double mjtNum");
_Static_assert(sizeof(mjWarningStat) == 2 * sizeof(int32_t)
               && offsetof(mjWarningStat, number) == sizeof(int32_t),
               "the kernels read mjWarningStat as (lastinfo, number) int32 pairs");
_Static_assert(sizeof(void*) == sizeof(int64_t), "the context holds addresses as int64");

typedef void (*fwa_kernel)(int64_t code, int64_t* ci, double** fp, int64_t** ip,
                           double* qpos, double* qvel, double* ctrl,
                           int64_t nq, int64_t nv, int64_t nu,
                           double* site_xpos, double* site_xmat, int64_t nsite,
                           double* xipos, double* cvel, double* subtree_com,
                           double* xfrc_applied, int64_t nbody,
                           int32_t* warning, int64_t nwarning,
                           double* sensordata, int64_t nsensordata);

static void run(const mjModel* m, mjData* d, int instance, int64_t code) {
  int64_t* ci = (int64_t*)d->plugin_data[instance];
  if (!ci || !ci[FWA_CI_ARMED]) {
    return;
  }
  fwa_kernel kernel = (fwa_kernel)(uintptr_t)ci[FWA_CI_KERNEL];
  int64_t* slots = ci + FWA_CI_P0;
  kernel(code, ci, (double**)slots, (int64_t**)slots,
         d->qpos, d->qvel, d->ctrl, m->nq, m->nv, m->nu,
         d->site_xpos, d->site_xmat, m->nsite,
         d->xipos, d->cvel, d->subtree_com, d->xfrc_applied, m->nbody,
         (int32_t*)d->warning, mjNWARNING, d->sensordata, m->nsensordata);
}

static int nstate(const mjModel* m, int instance) {
  return 0;
}

static int init(const mjModel* m, mjData* d, int instance) {
  d->plugin_data[instance] = 0;  // no context until the plant binds its own
  return 0;
}

static void copy(mjData* dest, const mjModel* m, const mjData* src, int instance) {
  dest->plugin_data[instance] = 0;  // a copy is not the plant's data
}

static void reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data, int instance) {
}

static void compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  run(m, d, instance, FWA_EVALUATE);
}

static void advance(const mjModel* m, mjData* d, int instance) {
  run(m, d, instance, FWA_ADVANCE);
}

mjPLUGIN_LIB_INIT(fwa_mj_stepping) {
  mjpPlugin plugin;
  mjp_defaultPlugin(&plugin);
  plugin.name = FWA_PLUGIN_NAME;
  plugin.capabilityflags = mjPLUGIN_PASSIVE;
  plugin.nstate = nstate;
  plugin.init = init;
  plugin.copy = copy;
  plugin.reset = reset;
  plugin.compute = compute;
  plugin.advance = advance;
  mjp_registerPlugin(&plugin);
}
