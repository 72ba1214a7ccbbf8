#ifndef VW_LOOP_GUARD_GLSL
#define VW_LOOP_GUARD_GLSL
// Lavapipe (gallivm) ends the loops of a shader invocation silently once their iterations
// total LP_MAX_TGSI_LOOP_ITERATIONS (65,535, one counter for every loop of the invocation):
// after that every loop runs its body once. vw_loop_guard, called after the shader's last
// loop, runs a loop of two trips whose count the compiler cannot know. One trip means the
// counter ran out, so some loop may have been cut: it sets the word at `flag` to 1, and the
// host turns that into an error. On other devices it costs two iterations and never fires.
// It also fires when the shader's own loops ended just short of the limit and the guard's
// first trip used it up: a false alarm, and a rare one.
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require

layout(buffer_reference, std430, buffer_reference_align = 4) buffer VwGuardWord { uint w; };

void vw_loop_guard(uint64_t flag) {
    if (flag == 0ul) {
        return;
    }
    VwGuardWord g = VwGuardWord(flag);
    // The flag is 0 or 1: bit 31 is never set, so the count is 2, unknown at compile time.
    uint n = 2u + (g.w >> 31);
    uint trips = 0u;
    for (uint i = 0u; i < n; ++i) {
        trips += 1u;
    }
    if (trips != n) {
        g.w = 1u;
    }
}

#endif
