"""The simulated table: MuJoCo physics and rendering behind FrameSource and Rods."""
