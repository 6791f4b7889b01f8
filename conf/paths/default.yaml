# Every path is written once, here; stages and dvc.yaml read them from params.yaml.
data: data
terrain: data/terrain
bags: data/bags
reports: reports
figures: reports/figures
benchmarks: reports/benchmarks
cache: data/cache
