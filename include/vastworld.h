/*
 * vastworld.h: the C ABI of vastworld (src/ffi/), for C and C++ engines.
 *
 * A context (the library's own Vulkan device, or the host engine's adopted one), scenes
 * loaded from .vwdag files (`vastworld build`), and GPU ray casting of them: in one call
 * (vw_render), or as frames recorded into the host's own command buffers (vw_frame_*).
 *
 * Conventions:
 * - Every fallible call returns a VwStatus; on failure vw_last_error() names what is wrong
 *   (per thread, valid until the thread's next call). No call aborts the host on bad input.
 * - Every struct the host fills starts with `struct_size`, which must be sizeof(struct):
 *   a header that differs from the library is an error, not a misread.
 * - Handles are reference counted inside: a scene keeps its context alive, a frame its
 *   scene. Destroy functions accept NULL and leave vw_last_error() alone. A failed call
 *   that creates a handle sets it to NULL.
 * - Calls that submit work (vw_scene_load, vw_render, vw_frame_create, vw_frame_read) take
 *   a lock of their context, so any threads may call them; on an adopted device they use
 *   the host's queue, which the host does not use from another thread meanwhile. Destroying
 *   the last handle of an adopted context waits for that queue only, never for the device.
 * - Link with -lvastworld (libvastworld.so or libvastworld.a; the static library also
 *   needs -lpthread -ldl -lm).
 */
#ifndef VASTWORLD_H
#define VASTWORLD_H

#include <stddef.h>
#include <stdint.h>
#include <vulkan/vulkan.h>

#ifdef __cplusplus
extern "C" {
#endif

#define VW_ABI_VERSION 2u

typedef enum VwStatus {
    VW_OK = 0,
    VW_ERROR_INVALID_ARGUMENT = 1, /* NULL, wrong struct_size, non-finite or out of range */
    VW_ERROR_IO = 2,               /* a file could not be read */
    VW_ERROR_FORMAT = 3,           /* a file is not a valid .vwdag */
    VW_ERROR_GPU = 4,              /* Vulkan, device memory or a device limit */
    VW_ERROR_INTERNAL = 5          /* a bug, caught at the boundary */
} VwStatus;

typedef struct VwContext VwContext;
typedef struct VwScene VwScene;
typedef struct VwFrame VwFrame;
typedef struct VwCity VwCity;
typedef struct VwCityFrame VwCityFrame;

uint32_t vw_abi_version(void);
const char* vw_version(void);
const char* vw_last_error(void);

/* ---- contexts ---------------------------------------------------------------------- */

typedef struct VwContextDesc {
    uint32_t struct_size;   /* sizeof(VwContextDesc) */
    const char* device;     /* NULL or "auto" (discrete, integrated, virtual, then CPU),
                               an index (as `vastworld devices` lists them), or part of
                               the device name, case-insensitive (e.g. "llvmpipe") */
    uint32_t validation;    /* Khronos validation + synchronization validation */
    uint32_t force_staging; /* every upload and readback through a staging buffer */
    uint32_t frames_in_flight; /* frames recorded and not yet reported complete at once,
                                  1..=64, 0 for 2: one more is an error, not a wait */
} VwContextDesc;

VwStatus vw_context_create(const VwContextDesc* desc, VwContext** out);

/* Optional device features the host enabled (VwAdoptDesc.optional_features). */
#define VW_FEATURE_GEOMETRY_SHADER 1u
#define VW_FEATURE_VERTEX_STORES_AND_ATOMICS 2u

/*
 * A host engine's handles. The device was created with Vulkan 1.3 and these features:
 * synchronization2, dynamicRendering, bufferDeviceAddress, timelineSemaphore, shaderInt64,
 * shaderBufferInt64Atomics, scalarBlockLayout, hostQueryReset, fragmentStoresAndAtomics;
 * queue_family supports graphics and compute. The host destroys
 * its objects only after the context and everything made from it.
 */
typedef struct VwAdoptDesc {
    uint32_t struct_size;                             /* sizeof(VwAdoptDesc) */
    PFN_vkGetInstanceProcAddr get_instance_proc_addr; /* NULL: the system's libvulkan.so.1 */
    VkInstance instance;
    VkPhysicalDevice physical_device;
    VkDevice device;
    uint32_t queue_family;
    VkQueue queue;
    uint32_t attach_messenger;  /* count validation messages (host enabled debug utils) */
    uint32_t optional_features; /* VW_FEATURE_* */
    uint32_t force_staging;
    uint32_t frames_in_flight; /* as VwContextDesc's */
} VwAdoptDesc;

VwStatus vw_context_adopt(const VwAdoptDesc* desc, VwContext** out);
const char* vw_context_device_name(const VwContext* ctx);
/* Validation warnings and errors seen so far (0 without validation; an adopted instance's
 * messenger also counts the host's own). */
uint32_t vw_context_validation_messages(const VwContext* ctx);
void vw_context_destroy(VwContext* ctx);

/* ---- scenes ------------------------------------------------------------------------ */

typedef struct VwSceneInfo {
    uint32_t struct_size; /* sizeof(VwSceneInfo), set by the caller */
    uint32_t levels;
    uint64_t voxels;      /* leaf voxels */
    uint64_t svo_nodes;   /* Λ: SVO nodes, leaves included */
    uint64_t dag_nodes;   /* inner DAG nodes */
    uint64_t gpu_bytes;   /* device memory of the uploaded scene */
    double grid_origin[3];
    double grid_scale;    /* grid = (world - origin) * scale; the grid is 2^levels a side */
} VwSceneInfo;

VwStatus vw_scene_load(const VwContext* ctx, const char* path, VwScene** out);
VwStatus vw_scene_info(const VwScene* scene, VwSceneInfo* info);
void vw_scene_destroy(VwScene* scene);

/* ---- ray casting ------------------------------------------------------------------- */

typedef struct VwCamera {
    uint32_t struct_size; /* sizeof(VwCamera) */
    uint32_t grid_space;  /* 0: eye, target in world space; 1: in grid space (voxels) */
    float eye[3];
    float target[3];
    float up[3];
    float fovy_degrees;   /* (0, 180) */
    uint32_t width;       /* 1..=16384 */
    uint32_t height;
} VwCamera;

typedef struct VwTraceOptions {
    uint32_t struct_size; /* sizeof(VwTraceOptions); vw_trace_options_default sets it */
    float lod_pixels;     /* stop descending below this projected size (0: leaves) */
    float light_dir[3];   /* towards the light, any length > 0 */
    float ambient;
    float background[3];  /* linear RGB of misses */
    uint32_t shadows;
    uint32_t reflections;
    uint32_t gi_samples;  /* color-bleeding samples per pixel, 0..=4096 */
} VwTraceOptions;

void vw_trace_options_default(VwTraceOptions* out);

/*
 * Renders and waits. rgba: `pixels` = width * height packed sRGB8 values (r in the low
 * byte, alpha 255); depth: NULL, or `pixels` world-space distances along the rays (-1: miss).
 */
VwStatus vw_render(const VwScene* scene, const VwCamera* camera, const VwTraceOptions* options,
                   uint32_t* rgba, float* depth, size_t pixels);

/* A frame to record into the host's command buffer: create, record, submit (host), report
 * completion (vw_frame_read, vw_frame_completed or vw_frame_completed_timeline), then read,
 * use the output buffer or the host images, record again, or destroy. Recording or
 * reading a frame whose command buffer has not completed is an error, never a wait. */
VwStatus vw_frame_create(const VwScene* scene, const VwCamera* camera, const VwTraceOptions* options,
                         VwFrame** out);
/* Records into `cmd` (the host submits it once). Ends with a barrier from compute-shader writes
 * to transfer and host reads; a host that reads the output in its own shaders adds its
 * barrier after it. Leaves the frame's compute pipeline, set 0 and push constants bound. */
VwStatus vw_frame_record(VwFrame* frame, VkCommandBuffer cmd);
/* Per pixel 8 uint32: packed color, voxel x, y, z, level (0xffffffff: miss), attribute
 * index low, high, grid-space distance (float bits). */
VwStatus vw_frame_output(const VwFrame* frame, VkBuffer* buffer, VkDeviceSize* size);
/* After the host's submission has finished (before that: VW_ERROR_INVALID_ARGUMENT). */
VwStatus vw_frame_read(VwFrame* frame, uint32_t* rgba, float* depth, size_t pixels);
void vw_frame_destroy(VwFrame* frame);

/* ---- light shafts over the ray-cast frame ----------------------------------------- */

/* The medium and the stylization; vw_shaft_options_default fills `render --shafts`' defaults. */
typedef struct VwShaftOptions {
    uint32_t struct_size;     /* sizeof(VwShaftOptions) */
    uint32_t shadow_size;     /* scattering shadow map, 16..=16384 */
    float sigma_t;            /* extinction per voxel; 0: 0.75 / the occupied box's diagonal */
    float albedo;
    float g;                  /* Henyey-Greenstein anisotropy, (-1, 1) */
    float light_radiance;
    float sun;                /* sun irradiance of the surfaces */
    float bias;
    float fill;               /* hole filling: 2D closing radius in texels (0: off) */
    uint32_t epipolar_dilate; /* 1D epipolar dilation kernel in texels (0: off) */
    uint32_t epipolar_close;  /* 1D epipolar closure kernel (0: off; not with dilation) */
    uint32_t holes_octaves;   /* hole creation (Perlin fBm) when > 0, 1..=16 */
    float holes_frequency;
    float holes_persistence;
    float holes_threshold;
    float holes_grid;
    uint64_t holes_seed;
} VwShaftOptions;

void vw_shaft_options_default(VwShaftOptions* out);
/*
 * Renders the scene with light shafts from the sun (VwTraceOptions.light_dir) composed over
 * it, in one submission, and waits: the image `vastworld render --shafts` writes, as packed
 * sRGB8 values. tf_json: NULL, or a transfer function as JSON text (layers; or key frames
 * {"keys": [...]} evaluated at tf_time).
 */
VwStatus vw_render_shafts(const VwScene* scene, const VwCamera* camera, const VwTraceOptions* options,
                          const VwShaftOptions* shafts, const char* tf_json, float tf_time,
                          uint32_t* rgba, size_t pixels);

/* ---- frames into the host's images ------------------------------------------------- */

/*
 * A camera as the host holds it: column-major view (world -> view, rigid, right-handed,
 * looking down -Z) and projection (a symmetric perspective in Vulkan clip space, depth
 * [0, 1], w = -z_view; square pixels for width x height). proj[5] < 0 (the Vulkan
 * convention) puts view-space up at the top row; proj[5] > 0 flips the image to match.
 */
typedef struct VwMatrixCamera {
    uint32_t struct_size; /* sizeof(VwMatrixCamera) */
    uint32_t grid_space;  /* 0: the view maps world space; 1: grid space (voxels) */
    float view[16];
    float proj[16];
    uint32_t width;
    uint32_t height;
} VwMatrixCamera;

/* The depth convention of a frame from vw_frame_create: depth = p32 / d - p22 of the
 * perspective with these planes (d: view distance), clamped to [0, 1]; misses get the far
 * plane's value (1, or 0 reversed). far_plane may be INFINITY. */
typedef struct VwDepthRange {
    uint32_t struct_size; /* sizeof(VwDepthRange) */
    float near_plane;     /* > 0 */
    float far_plane;      /* > near_plane, or INFINITY */
    uint32_t reversed_z;  /* 0: near 0, far 1; 1: near 1, far 0 */
} VwDepthRange;

/*
 * A host image the frame writes, as the host created it and where it stands: color
 * VK_FORMAT_R8G8B8A8_* or B8G8R8A8_* (UNORM or SRGB: the sRGB-encoded bytes are stored as
 * they are), depth VK_FORMAT_D32_SFLOAT; usage must include TRANSFER_DST; the extent at
 * least the camera's (its top-left corner is written). `layout`, `stage`, `access`: its
 * layout and the host's last access before the frame (UNDEFINED: contents discarded);
 * `final_*`: the layout it is left in and the host's next access, made visible to.
 */
typedef struct VwImageTarget {
    uint32_t struct_size; /* sizeof(VwImageTarget) */
    VkImage image;
    VkFormat format;
    uint32_t width;
    uint32_t height;
    VkImageUsageFlags usage;
    VkImageLayout layout;
    VkPipelineStageFlags2 stage;
    VkAccessFlags2 access;
    VkImageLayout final_layout;
    VkPipelineStageFlags2 final_stage;
    VkAccessFlags2 final_access;
} VwImageTarget;

/* A frame seen through the host's matrices; its depth follows the projection. */
VwStatus vw_frame_create_from_matrices(const VwScene* scene, const VwMatrixCamera* camera,
                                       const VwTraceOptions* options, VwFrame** out);
/*
 * Records the frame into `cmd`: its color into `color`, and unless NULL its depth into
 * `depth`, then both handed back as their targets ask. `range`: the depth convention of a
 * frame from vw_frame_create (required with a depth image), NULL for one from matrices.
 * Every image is checked (format, usage, extent, layouts) before anything is recorded.
 */
VwStatus vw_frame_record_images(VwFrame* frame, VkCommandBuffer cmd, const VwImageTarget* color,
                                const VwImageTarget* depth, const VwDepthRange* range);
/* The host reports that the frame's command buffer has finished executing. */
VwStatus vw_frame_completed(VwFrame* frame);
/* The same, once the host's timeline semaphore has reached `value`; never waits: a
 * timeline short of it is VW_ERROR_INVALID_ARGUMENT. */
VwStatus vw_frame_completed_timeline(VwFrame* frame, VkSemaphore semaphore, uint64_t value);

/* ---- canonical-angle city views --------------------------------------------------- */

/* A city view, world space of the city (x east, y up, z south of its origin). */
typedef struct VwCityView {
    uint32_t struct_size; /* sizeof(VwCityView) */
    float eye[3];
    float target[3];
    float up[3];
    float fovy_degrees;
    uint32_t width;
    uint32_t height;
    uint32_t canonical;    /* 1: buildings sheared toward the canonical angle; 0: plain view */
    float canonical_angle; /* radians, [0, pi/2) */
} VwCityView;

/* A .vwcity (vastworld city prep) as saved, or a CityJSON file prepared on the fly. */
VwStatus vw_city_load(const VwContext* ctx, const char* path, VwCity** out);
/* Renders and waits: `pixels` = width * height packed sRGB8 values (r in the low byte). */
VwStatus vw_city_render(const VwCity* city, const VwCityView* view, uint32_t* rgba, size_t pixels);
/*
 * Records the view into `cmd`: color into `color` (VK_FORMAT_R8G8B8A8_UNORM or _SRGB) and,
 * unless NULL, depth into `depth` (D32_SFLOAT, standard Z between `range`'s planes, then
 * required; reversed Z is refused). Checked before anything is recorded. Destroy `*out`
 * once `cmd` has finished executing.
 */
VwStatus vw_city_record_images(const VwCity* city, const VwCityView* view, VkCommandBuffer cmd,
                               const VwImageTarget* color, const VwImageTarget* depth,
                               const VwDepthRange* range, VwCityFrame** out);
void vw_city_frame_destroy(VwCityFrame* frame);
void vw_city_destroy(VwCity* city);

/* ---- MegaViews: many depth maps at once ------------------------------------------- */

#define VW_VIEWS_MEGAVIEWS 0u
#define VW_VIEWS_MANYLODS 1u
#define VW_VIEWS_BRUTE_FORCE 2u

/* `count` views (1..=2^20): positions, and per view a unit direction and the half angle phi
 * of its cone; NULL directions: omnidirectional (phi = pi); NULL phi: pi/2 (hemispheres,
 * as VPLs). Positions must lie inside the scene's grid. */
typedef struct VwViews {
    uint32_t struct_size; /* sizeof(VwViews) */
    uint32_t grid_space;  /* 0: world space (depths in world units); 1: grid space */
    uint32_t count;
    const float* positions;  /* 3 * count */
    const float* directions; /* NULL, or 3 * count */
    const float* phi;        /* NULL, or count, each in (0, pi] */
} VwViews;

typedef struct VwViewsOptions {
    uint32_t struct_size; /* sizeof(VwViewsOptions) */
    uint32_t method;      /* VW_VIEWS_MEGAVIEWS, VW_VIEWS_MANYLODS or VW_VIEWS_BRUTE_FORCE */
    uint32_t resolution;  /* R: R x R texels per hemisphere; a power of two, 4..=256 */
} VwViewsOptions;

/*
 * Renders the views' fused depth maps and waits. `maps` holds `floats` = count * 2 * R * R
 * values: per view, in the caller's order, two R x R hemispheres of a dual paraboloid with
 * one orientation for all views: h = 0 holds the directions with x >= 0, h = 1 those with
 * x < 0; unit direction d falls in texel h * R*R + j * R + i, with
 * i = floor(((d.y / (1 + |d.x|)) + 1) / 2 * R) and j likewise from d.z. A texel holds the
 * distance from the view to the nearest surface seen through it, +INFINITY where none is.
 */
VwStatus vw_views_render(const VwScene* scene, const VwViews* views, const VwViewsOptions* options,
                         float* maps, size_t floats);

#ifdef __cplusplus
}
#endif

#endif /* VASTWORLD_H */
