// Embeds vastworld in a C++ program through its C ABI (include/vastworld.h): creates a
// validated context, loads a .vwdag scene, ray casts it on the GPU with shadows, and
// writes the image as a binary PPM. `scripts/cpp-example` builds and runs it (make test).
//
//   render SCENE.vwdag OUT.ppm [WIDTH HEIGHT]      (VASTWORLD_DEVICE picks the device)

#include "vastworld.h"

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

namespace {

int fail(const char* what) {
    std::fprintf(stderr, "%s failed: %s\n", what, vw_last_error());
    return 1;
}

// Destroys the handles whatever way main returns (destroy functions accept NULL).
struct Handles {
    VwContext* ctx = nullptr;
    VwScene* scene = nullptr;
    ~Handles() {
        vw_scene_destroy(scene);
        vw_context_destroy(ctx);
    }
};

// Writes through a temporary file, so a failed write keeps an existing image.
bool write_ppm(const std::string& path, uint32_t w, uint32_t h, const std::vector<uint32_t>& rgba) {
    const std::string tmp = path + ".tmp";
    std::FILE* f = std::fopen(tmp.c_str(), "wb");
    if (!f) return false;
    std::fprintf(f, "P6\n%u %u\n255\n", w, h);
    std::vector<unsigned char> row(3 * static_cast<size_t>(w));
    bool ok = true;
    for (uint32_t y = 0; y < h && ok; ++y) {
        for (uint32_t x = 0; x < w; ++x) {
            const uint32_t c = rgba[static_cast<size_t>(y) * w + x];
            row[3 * x] = c & 0xff;
            row[3 * x + 1] = (c >> 8) & 0xff;
            row[3 * x + 2] = (c >> 16) & 0xff;
        }
        ok = std::fwrite(row.data(), 1, row.size(), f) == row.size();
    }
    ok = std::fclose(f) == 0 && ok;
    if (!ok || std::rename(tmp.c_str(), path.c_str()) != 0) {
        std::remove(tmp.c_str());
        return false;
    }
    return true;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 3 && argc != 5) {
        std::fprintf(stderr, "usage: %s SCENE.vwdag OUT.ppm [WIDTH HEIGHT]\n", argv[0]);
        return 2;
    }
    const uint32_t w = argc == 5 ? static_cast<uint32_t>(std::strtoul(argv[3], nullptr, 10)) : 320;
    const uint32_t h = argc == 5 ? static_cast<uint32_t>(std::strtoul(argv[4], nullptr, 10)) : 240;
    if (vw_abi_version() != VW_ABI_VERSION) {
        std::fprintf(stderr, "header ABI %u, library ABI %u\n", VW_ABI_VERSION, vw_abi_version());
        return 1;
    }

    VwContextDesc cd{};
    cd.struct_size = sizeof cd;
    cd.device = std::getenv("VASTWORLD_DEVICE");
    cd.validation = 1;
    Handles h_;
    if (vw_context_create(&cd, &h_.ctx) != VW_OK) return fail("vw_context_create");
    if (vw_scene_load(h_.ctx, argv[1], &h_.scene) != VW_OK) return fail("vw_scene_load");
    VwContext* ctx = h_.ctx;
    VwScene* scene = h_.scene;
    VwSceneInfo info{};
    info.struct_size = sizeof info;
    if (vw_scene_info(scene, &info) != VW_OK) return fail("vw_scene_info");

    // Grid space: the scene is a cube of 2^levels voxels; look at it from a high corner.
    const float side = static_cast<float>(1u << info.levels);
    VwCamera cam{};
    cam.struct_size = sizeof cam;
    cam.grid_space = 1;
    const float eye[3] = {1.15f * side, 0.85f * side, 1.3f * side};
    const float target[3] = {0.5f * side, 0.25f * side, 0.5f * side};
    for (int k = 0; k < 3; ++k) {
        cam.eye[k] = eye[k];
        cam.target[k] = target[k];
    }
    cam.up[1] = 1.0f;
    cam.fovy_degrees = 50.0f;
    cam.width = w;
    cam.height = h;
    VwTraceOptions opts;
    vw_trace_options_default(&opts);
    opts.shadows = 1;

    const size_t n = static_cast<size_t>(w) * h;
    std::vector<uint32_t> rgba(n);
    std::vector<float> depth(n);
    if (vw_render(scene, &cam, &opts, rgba.data(), depth.data(), n) != VW_OK) return fail("vw_render");

    // A bad argument is an error with a message, not a crash.
    VwCamera bad = cam;
    bad.fovy_degrees = 0.0f;
    if (vw_render(scene, &bad, &opts, rgba.data(), nullptr, n) != VW_ERROR_INVALID_ARGUMENT) {
        std::fprintf(stderr, "a zero field of view was accepted\n");
        return 1;
    }
    std::printf("as expected, refused: %s\n", vw_last_error());

    size_t hits = 0;
    float nearest = 1e30f;
    for (float d : depth) {
        if (d >= 0.0f) {
            ++hits;
            if (d < nearest) nearest = d;
        }
    }
    const uint32_t messages = vw_context_validation_messages(ctx);
    std::printf("vastworld %s on %s: %u levels, %llu voxels; %ux%u rendered, %zu pixels hit, nearest %.3f\n",
                vw_version(), vw_context_device_name(ctx), info.levels,
                static_cast<unsigned long long>(info.voxels), w, h, hits, hits ? nearest : -1.0f);
    if (messages != 0) {
        std::fprintf(stderr, "%u validation messages\n", messages);
        return 1;
    }
    if (hits == 0 || hits == n) {
        std::fprintf(stderr, "the view shows no scene, or nothing else\n");
        return 1;
    }
    if (!write_ppm(argv[2], w, h, rgba)) {
        std::fprintf(stderr, "cannot write %s\n", argv[2]);
        return 1;
    }
    std::printf("wrote %s\n", argv[2]);
    return 0;
}
