# The paper's encoder: DINOv3 ViT-S/16 with pretrained weights from a local path (a Hugging
# Face folder, a .safetensors file or the official .pth; never downloaded). Frozen.
_target_: marstrav.models.image_encoder.DinoV3ImageEncoder
name: dinov3_local
weights_path: ${paths.data}/weights/dinov3-vits16
hidden_size: 384
num_hidden_layers: 12
num_attention_heads: 6
intermediate_size: 1536
patch_size: 16
num_register_tokens: 4
image_size_px: 224
seed: 0
caveat: null
