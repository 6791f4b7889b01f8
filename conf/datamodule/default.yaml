# Loaders over the dataset stage's output (marstrav.data.shards format).
_target_: marstrav.data.datamodule.CostmapDataModule
dataset_dir: ${paths.dataset}
batch_size: ${train.batch_size}
num_workers: 0                # 2 shared cores; raise on a bigger machine
seed: ${train.seed}
augment: ${train.augment}
pin_memory: false
# Clean-image embeddings of the frozen encoder, encoded once (null: always encode).
embedding_cache_dir: ${paths.cache}/embeddings
# Validate on every k-th val frame: neighbouring frames (0.15-0.45 m apart) share most
# labelled cells, so k > 1 costs little accuracy (the default experiment uses 3).
val_frame_stride: 1
