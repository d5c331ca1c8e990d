// Pose-graph optimisation time (seed 002 Table II "Optimize graph": 2 ms): a 100-node ring with noisy odometry and
// loop edges, re-initialised from the odometry before every solve. Run: build/bin/bench_pose_graph
// --benchmark_repetitions=5 --benchmark_report_aggregates_only=true  (report the median).
#include <benchmark/benchmark.h>

#include "pose_graph_fixture.h"
#include "rgbdslam/backend/pose_graph.h"

using namespace rgbdslam;

static void BM_OptimizePoseGraph(benchmark::State& state) {
  const int nodes = int(state.range(0));
  const test::RingGraph ring = test::makeRing(nodes, 0.01, 0.01, 7);
  PoseGraphOptimizerOptions options;
  for (auto _ : state) {
    PoseGraph g = ring.graph;
    const PoseGraphReport r = optimizePoseGraph(g, options);
    benchmark::DoNotOptimize(r.final_cost);
    state.counters["iterations"] = r.iterations;
  }
  state.counters["edges"] = double(ring.graph.edges.size());
}
BENCHMARK(BM_OptimizePoseGraph)->Arg(100)->Arg(30)->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
