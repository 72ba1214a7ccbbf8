#version 460
// Turns the queue counter into the VkDispatchIndirectCommand of the next pass, so the GPU
// sizes its own work without a CPU round trip.
layout(local_size_x = 1) in;
layout(constant_id = 0) const uint GROUP = 256;

layout(std430, set = 0, binding = 0) readonly buffer Counter { uint count; };
layout(std430, set = 0, binding = 1) writeonly buffer Args { uint groups_x; uint groups_y; uint groups_z; };

void main() {
    groups_x = (count + GROUP - 1u) / GROUP;
    groups_y = 1u;
    groups_z = 1u;
}
