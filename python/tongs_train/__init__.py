"""tongs_train: the trainer of tongs' grasp classifier (GPD's 15-channel LeNet).

Modules:
  dataset  - reader of `tongs datagen` datasets (numpy memmap; format in docs/training.md)
  model    - GPD's LeNet in PyTorch, GPD's flatten order
  export   - writer of the project weight format (nn/README.md, nn/weights.cc)
  png      - a dependency-free PNG writer and line plot (learning curves)
  train    - the training loop and CLI (python3 -m tongs_train)
"""
