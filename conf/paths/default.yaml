# Every path is written once, here; stages and dvc.yaml read them from params.yaml.
data: data
terrain: data/terrain
bags: data/bags
odometry: data/odometry
labels: data/labels
dataset: data/dataset
reports: reports
figures: reports/figures
benchmarks: reports/benchmarks
cache: data/cache
encoders: data/encoders
