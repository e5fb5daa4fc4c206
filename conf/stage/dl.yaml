name: dl
rows: [dl]
