#ifndef VW_PORTABLE_GLSL
#define VW_PORTABLE_GLSL
// Arithmetic whose result Vulkan leaves open, in forms defined on every device. Lavapipe
// happens to give the mathematical answer for both originals; GPUs need not.

// a mod n in [0, n), for n > 0. `%` of a negative operand is undefined (OpSMod/OpSRem);
// integer division is defined for negative operands (it truncates toward zero).
int vw_floor_mod(int a, int n) {
    int r = a - (a / n) * n;
    return r < 0 ? r + n : r;
}

// Neither infinite nor NaN, from the bits: without the SignedZeroInfNanPreserve execution
// mode a compiler may assume isinf/isnan false and drop them.
bool vw_finite(float x) {
    return (floatBitsToUint(x) & 0x7F800000u) != 0x7F800000u;
}
#endif
