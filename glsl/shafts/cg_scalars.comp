#version 460
// CGLS scalar updates on the GPU (one thread) so iterations need no readback.
// s: 0 γ, 1 q·q, 2 ‖s‖², 3 ‖r‖², 4 ‖Tᵀb‖², 5 stop, 6 α, 7 β, 8 done, 9 iterations.
layout(local_size_x = 1) in;

layout(push_constant) uniform Push { uint phase; float tol2; } pc;

layout(std430, set = 0, binding = 0) buffer S { float s[]; };
layout(std430, set = 0, binding = 1) buffer R { float residuals[]; };

void main() {
    if (pc.phase == 0u) {
        s[5] = pc.tol2 * max(s[4], 1.17549435e-38);
        residuals[0] = sqrt(s[3]);
        s[8] = 0.0;
        s[9] = 0.0;
    } else if (pc.phase == 1u) {
        // The loop test γ > stop and the q·q = 0 break of LightTransport::solve.
        if (s[8] == 0.0 && (!(s[0] > s[5]) || s[1] == 0.0)) s[8] = 1.0;
        s[6] = s[8] != 0.0 ? 0.0 : s[0] / s[1];
    } else {
        if (s[8] == 0.0) {
            s[7] = s[2] / s[0];
            s[0] = s[2];
            s[9] += 1.0;
            residuals[uint(s[9])] = sqrt(s[3]);
        } else {
            s[7] = 0.0;
        }
    }
}
