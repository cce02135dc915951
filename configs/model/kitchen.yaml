# Paper, Franka Kitchen: 3 layers, 3 heads, hidden 60.
hidden: 60
layers: 3
heads: 3
