// The ops whose kernels every csrc/simd/kernels_<isa>.cpp compiles: adding an op adds
// its two lines here. The plain interfaces (kernel.h) come first, compiled for the
// baseline ISA like the entry points that share them; the target pragma of the path
// (simd.h) then applies to the kernels only.
#pragma once

#include "correlation1d/kernel.h"
#include "disparity_warp/kernel.h"
#include "smoothness/kernel.h"

#include "simd/simd.h"

#include "correlation1d/kernel_impl.h"
#include "disparity_warp/kernel_impl.h"
#include "smoothness/kernel_impl.h"
