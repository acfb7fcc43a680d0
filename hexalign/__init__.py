"""hexalign: controller-design workbench for cooperative posture adjustment with two Stewart platforms."""
