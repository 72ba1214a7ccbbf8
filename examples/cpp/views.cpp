// Drives MegaViews through vastworld's C ABI (include/vastworld.h): loads a .vwdag, places a
// grid of omnidirectional views above the scene, renders their depth maps by MegaViews and
// by ManyLoDs (vw_views_render), checks that both see the scene, and writes the first
// view's two hemispheres side by side as a binary PGM (near = bright).
// `scripts/cpp-example` builds and runs it (make test).
//
//   views SCENE.vwdag OUT.pgm [VIEWS_PER_SIDE]      (VASTWORLD_DEVICE picks the device)

#include "vastworld.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

namespace {

int fail(const char* what) {
    std::fprintf(stderr, "%s failed: %s\n", what, vw_last_error());
    return 1;
}

struct Handles {
    VwContext* ctx = nullptr;
    VwScene* scene = nullptr;
    ~Handles() {
        vw_scene_destroy(scene);
        vw_context_destroy(ctx);
    }
};

// One view's 2 R x R hemispheres (texel h*R*R + j*R + i) as a 2R x R grey image.
bool write_pgm(const std::string& path, const float* map, uint32_t r) {
    float far = 0.0f;
    for (size_t k = 0; k < 2u * r * r; ++k)
        if (std::isfinite(map[k]) && map[k] > far) far = map[k];
    const std::string tmp = path + ".tmp";
    std::FILE* f = std::fopen(tmp.c_str(), "wb");
    if (!f) return false;
    std::fprintf(f, "P5\n%u %u\n255\n", 2 * r, r);
    std::vector<unsigned char> row(2 * static_cast<size_t>(r));
    bool ok = true;
    for (uint32_t j = 0; j < r && ok; ++j) {
        for (uint32_t h = 0; h < 2; ++h)
            for (uint32_t i = 0; i < r; ++i) {
                const float d = map[h * r * r + j * r + i];
                row[h * r + i] = std::isfinite(d) && far > 0.0f
                                     ? static_cast<unsigned char>(255.0f * (1.0f - 0.9f * d / far))
                                     : 0;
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
    if (argc != 3 && argc != 4) {
        std::fprintf(stderr, "usage: %s SCENE.vwdag OUT.pgm [VIEWS_PER_SIDE]\n", argv[0]);
        return 2;
    }
    const uint32_t side_views = argc == 4 ? static_cast<uint32_t>(std::strtoul(argv[3], nullptr, 10)) : 8;
    if (side_views == 0 || side_views > 256) {
        std::fprintf(stderr, "VIEWS_PER_SIDE must be 1..=256\n");
        return 2;
    }
    VwContextDesc cd{};
    cd.struct_size = sizeof cd;
    cd.device = std::getenv("VASTWORLD_DEVICE");
    cd.validation = 1;
    Handles hs;
    if (vw_context_create(&cd, &hs.ctx) != VW_OK) return fail("vw_context_create");
    if (vw_scene_load(hs.ctx, argv[1], &hs.scene) != VW_OK) return fail("vw_scene_load");
    VwSceneInfo info{};
    info.struct_size = sizeof info;
    if (vw_scene_info(hs.scene, &info) != VW_OK) return fail("vw_scene_info");

    // A square of views (grid space) at 3/4 of the scene's height.
    const float side = static_cast<float>(1u << info.levels);
    std::vector<float> positions;
    for (uint32_t z = 0; z < side_views; ++z)
        for (uint32_t x = 0; x < side_views; ++x) {
            positions.push_back((x + 0.5f) / side_views * side);
            positions.push_back(0.75f * side);
            positions.push_back((z + 0.5f) / side_views * side);
        }
    VwViews views{};
    views.struct_size = sizeof views;
    views.grid_space = 1;
    views.count = side_views * side_views;
    views.positions = positions.data();
    const uint32_t r = 32;
    const size_t floats = static_cast<size_t>(views.count) * 2 * r * r;
    std::vector<float> mega(floats), many(floats);
    VwViewsOptions vo{};
    vo.struct_size = sizeof vo;
    vo.resolution = r;
    vo.method = VW_VIEWS_MEGAVIEWS;
    if (vw_views_render(hs.scene, &views, &vo, mega.data(), floats) != VW_OK) return fail("vw_views_render (MegaViews)");
    vo.method = VW_VIEWS_MANYLODS;
    if (vw_views_render(hs.scene, &views, &vo, many.data(), floats) != VW_OK) return fail("vw_views_render (ManyLoDs)");

    // 0 views is an error with a message, not a crash.
    VwViews none = views;
    none.count = 0;
    if (vw_views_render(hs.scene, &none, &vo, mega.data(), 0) != VW_ERROR_INVALID_ARGUMENT) {
        std::fprintf(stderr, "0 views were accepted\n");
        return 1;
    }
    std::printf("as expected, refused: %s\n", vw_last_error());

    size_t seen_mega = 0, seen_many = 0;
    for (size_t k = 0; k < floats; ++k) {
        seen_mega += std::isfinite(mega[k]);
        seen_many += std::isfinite(many[k]);
    }
    std::printf("%u views, R = %u: MegaViews sees %zu of %zu texels, ManyLoDs %zu\n", views.count, r, seen_mega,
                floats, seen_many);
    // From above the scene every view sees some of it below, never all around; the two
    // methods approximate the same maps (MegaViews shares nodes between close views).
    const double ratio = static_cast<double>(seen_mega) / static_cast<double>(seen_many > 0 ? seen_many : 1);
    if (seen_mega < floats / 50 || seen_mega >= floats || ratio < 0.9 || ratio > 1.1) {
        std::fprintf(stderr, "the maps are not plausible: %zu and %zu of %zu texels seen\n", seen_mega,
                     seen_many, floats);
        return 1;
    }
    if (!write_pgm(argv[2], mega.data(), r)) {
        std::fprintf(stderr, "writing %s failed\n", argv[2]);
        return 1;
    }
    if (vw_context_validation_messages(hs.ctx) != 0) {
        std::fprintf(stderr, "validation messages\n");
        return 1;
    }
    std::printf("wrote %s\n", argv[2]);
    return 0;
}
