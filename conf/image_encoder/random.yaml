# An ablation, never a fallback: the DINOv3 ViT-S/16 architecture from a fixed, seeded
# random init. Its embeddings carry no pretrained semantics; runs are tagged
# image_encoder_pretrained=false and the report calls the image-branch findings not testable.
_target_: marstrav.models.image_encoder.DinoV3ImageEncoder
name: random
weights_path: null
hidden_size: 384
num_hidden_layers: 12
num_attention_heads: 6
intermediate_size: 1536
patch_size: 16
num_register_tokens: 4
image_size_px: 112
seed: 0
caveat: null
