// FLANN adapter: nearest-neighbour distances for Gaussian initialisation.
#pragma once

#include <vector>

namespace smokegs::glue {

// For each point of xyz ([N][3]) the root mean squared distance to its k nearest other
// points (INRIA 3DGS's initial scale: sqrt(mean of the k squared distances)), with an
// exact kd-tree search. Fewer than k others: the mean over those present; 0 when N < 2.
std::vector<float> MeanNeighbourDistance(const std::vector<float>& xyz, int k = 3);

}  // namespace smokegs::glue
